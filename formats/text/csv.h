#pragma once
// Delimited text tables (CSV): a header row, then one record per line. Fields may be quoted with '"' (RFC 4180,
// "" inside quotes is a quote); lines starting with '#' and blank lines are skipped; the delimiter is ',', ';' or
// tab, detected from the header unless given. A UTF-8 byte order mark before the header is skipped.
#include <istream>
#include <ostream>
#include <string>
#include <vector>

namespace geoloc {

struct CsvOptions {
  char delimiter = 0;  // 0: detect from the header line (',', ';' or '\t')
};

struct CsvTable {
  std::string source;                          // file name, for error messages
  char delimiter = ',';
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;  // every row has header.size() fields
  std::vector<int> line_numbers;               // 1-based line of each row in the source

  // Index of the column with this name (case-insensitive), or -1.
  int FindColumn(const std::string& name) const;
  // Index of the first column matching one of `names`; throws InputError listing the header when none does.
  int RequireColumn(const std::vector<std::string>& names) const;
  // The field parsed as a finite double; throws InputError naming source:line, column and value.
  double GetDouble(size_t row, int column) const;
};

// Throws InputError naming the source and line for an empty input, a missing header, unbalanced quotes, or a row
// whose field count differs from the header's.
CsvTable ReadCsv(std::istream& in, const std::string& source, const CsvOptions& options = CsvOptions());
CsvTable ReadCsvFile(const std::string& path, const CsvOptions& options = CsvOptions());

// Writes one record, quoting fields that contain the delimiter, quotes or line breaks.
void WriteCsvRow(std::ostream& out, const std::vector<std::string>& fields, char delimiter = ',');

}  // namespace geoloc
