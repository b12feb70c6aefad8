#include "formats/text/csv.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>

#include "formats/core/error.h"

namespace geoloc {
namespace {
std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

std::string Trim(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const size_t e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

// Splits one logical record; `line` may hold embedded newlines if quotes spanned lines.
bool SplitRecord(const std::string& line, char delim, std::vector<std::string>* fields) {
  fields->clear();
  std::string cur;
  bool in_quotes = false, was_quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (in_quotes) {
      if (c == '"') {
        if (i + 1 < line.size() && line[i + 1] == '"') {
          cur += '"';
          ++i;
        } else {
          in_quotes = false;
        }
      } else {
        cur += c;
      }
    } else if (c == '"' && Trim(cur).empty()) {
      in_quotes = true;
      was_quoted = true;
      cur.clear();
    } else if (c == delim) {
      fields->push_back(was_quoted ? cur : Trim(cur));
      cur.clear();
      was_quoted = false;
    } else {
      cur += c;
    }
  }
  if (in_quotes) return false;
  fields->push_back(was_quoted ? cur : Trim(cur));
  return true;
}
}  // namespace

int CsvTable::FindColumn(const std::string& name) const {
  const std::string n = Lower(name);
  for (size_t i = 0; i < header.size(); ++i) {
    if (Lower(header[i]) == n) return static_cast<int>(i);
  }
  return -1;
}

int CsvTable::RequireColumn(const std::vector<std::string>& names) const {
  for (const std::string& n : names) {
    const int i = FindColumn(n);
    if (i >= 0) return i;
  }
  std::string wanted, have;
  for (const std::string& n : names) wanted += (wanted.empty() ? "" : " or ") + n;
  for (const std::string& h : header) have += (have.empty() ? "" : ", ") + h;
  throw InputError(source, "header", have, "expected a column named " + wanted);
}

double CsvTable::GetDouble(size_t row, int column) const {
  const std::string& s = rows[row][static_cast<size_t>(column)];
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size() || !std::isfinite(v)) {
    throw InputError(source + ":" + std::to_string(line_numbers[row]), header[static_cast<size_t>(column)], s,
                     "expected a finite number");
  }
  return v;
}

CsvTable ReadCsv(std::istream& in, const std::string& source, const CsvOptions& options) {
  CsvTable table;
  table.source = source;
  std::string line;
  int line_no = 0;
  bool have_header = false;
  std::vector<std::string> fields;
  while (std::getline(in, line)) {
    ++line_no;
    const int record_line = line_no;
    if (line_no == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);  // a UTF-8 byte order mark (spreadsheet exports)
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (Trim(line).empty() || Trim(line)[0] == '#') continue;
    if (!have_header) {
      table.delimiter = options.delimiter;
      if (table.delimiter == 0) {
        table.delimiter = line.find(',') != std::string::npos   ? ','
                          : line.find(';') != std::string::npos ? ';'
                          : line.find('\t') != std::string::npos ? '\t'
                                                                 : ',';
      }
    }
    // A quoted field may span lines.
    while (!SplitRecord(line, table.delimiter, &fields)) {
      std::string next;
      if (!std::getline(in, next)) {
        throw InputError(source + ":" + std::to_string(record_line), "record", line.substr(0, 60),
                         "unbalanced quotes: the file ends inside a quoted field");
      }
      ++line_no;
      if (!next.empty() && next.back() == '\r') next.pop_back();
      line += "\n" + next;
    }
    if (!have_header) {
      table.header = fields;
      have_header = true;
      continue;
    }
    if (fields.size() != table.header.size()) {
      throw InputError(source + ":" + std::to_string(record_line), "record", line.substr(0, 80),
                       "has " + std::to_string(fields.size()) + " fields, the header has " +
                           std::to_string(table.header.size()));
    }
    table.rows.push_back(fields);
    table.line_numbers.push_back(record_line);
  }
  if (in.bad()) throw InputError(source, "file", source, "read error");
  if (!have_header) throw InputError(source, "header", "", "the file is empty: expected a header line");
  return table;
}

CsvTable ReadCsvFile(const std::string& path, const CsvOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "file", path, "cannot open for reading");
  return ReadCsv(in, path, options);
}

void WriteCsvRow(std::ostream& out, const std::vector<std::string>& fields, char delimiter) {
  for (size_t i = 0; i < fields.size(); ++i) {
    if (i) out << delimiter;
    const std::string& f = fields[i];
    if (f.find_first_of(std::string("\"\n\r") + delimiter) != std::string::npos) {
      out << '"';
      for (char c : f) out << (c == '"' ? "\"\"" : std::string(1, c));
      out << '"';
    } else {
      out << f;
    }
  }
  out << '\n';
}

}  // namespace geoloc
