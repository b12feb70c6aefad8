#include "formats/flight_log/flight_log.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>
#include <sstream>

#include "formats/core/atomic_file.h"
#include "formats/core/error.h"
#include "formats/geometry/angles.h"
#include "formats/text/csv.h"

namespace geoloc {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kFeetToMetres = 0.3048;

std::string Num(double v, int precision = 3) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.*f", precision, v);
  return buf;
}

// Seconds since 1970 of a civil date and time taken as UTC (timegm: no time zone, no DST).
double CivilToEpoch(int year, int month, int day, int hour, int minute, double second) {
  std::tm tm{};
  tm.tm_year = year - 1900;
  tm.tm_mon = month - 1;
  tm.tm_mday = day;
  tm.tm_hour = hour;
  tm.tm_min = minute;
  tm.tm_sec = 0;
  return static_cast<double>(timegm(&tm)) + second;
}

bool ValidCivil(int year, int month, int day, int hour, int minute, double second) {
  return year >= 1970 && year <= 2200 && month >= 1 && month <= 12 && day >= 1 && day <= 31 && hour >= 0 && hour <= 23 && minute >= 0 &&
         minute <= 59 && second >= 0 && second < 61;
}

// "YYYY-MM-DD HH:MM:SS[.fff]", "YYYY-MM-DDTHH:MM:SS[.fff][Z]" or EXIF's "YYYY:MM:DD HH:MM:SS": seconds since 1970
// of that civil time read as UTC. False when malformed.
bool ParseCivilTime(const std::string& text, double* epoch_s) {
  int y = 0, mo = 0, d = 0, h = 0, mi = 0, consumed = 0;
  double s = 0;
  char sep1 = 0, sep2 = 0, sep3 = 0;
  if (std::sscanf(text.c_str(), "%4d%c%2d%c%2d%c%2d:%2d:%lf%n", &y, &sep1, &mo, &sep2, &d, &sep3, &h, &mi, &s, &consumed) != 9) return false;
  if (!((sep1 == '-' && sep2 == '-') || (sep1 == ':' && sep2 == ':')) || !(sep3 == ' ' || sep3 == 'T')) return false;
  std::string rest = text.substr(static_cast<size_t>(consumed));
  while (!rest.empty() && rest.back() == ' ') rest.pop_back();
  if (!(rest.empty() || rest == "Z" || rest == "z")) return false;
  if (!ValidCivil(y, mo, d, h, mi, s) || !std::isfinite(s)) return false;
  *epoch_s = CivilToEpoch(y, mo, d, h, mi, s);
  return true;
}

struct Columns {
  int lat = -1, lon = -1, height = -1, heading = -1, pitch = -1, roll = -1, photo = -1;
  double height_scale = 1;  // to metres
};

// An optional numeric field: NaN when the column is absent or the field empty; InputError when not a number.
double OptionalNumber(const CsvTable& t, size_t row, int column) {
  if (column < 0 || t.rows[row][static_cast<size_t>(column)].empty()) return kNaN;
  return t.GetDouble(row, column);
}

void CheckRange(const CsvTable& t, size_t row, int column, double v, double lo, double hi, const std::string& what) {
  if (std::isfinite(v) && (v < lo || v > hi)) {
    throw InputError(t.source + ":" + std::to_string(t.line_numbers[row]), t.header[static_cast<size_t>(column)], t.rows[row][static_cast<size_t>(column)],
                     what + " must be in [" + Num(lo, 0) + ", " + Num(hi, 0) + "]");
  }
}

}  // namespace

std::string FormatUtcTime(double time_utc_s) {
  const double whole = std::floor(time_utc_s);
  long long ms = std::llround((time_utc_s - whole) * 1000.0);
  std::time_t t = static_cast<std::time_t>(whole);
  if (ms == 1000) {
    ms = 0;
    ++t;
  }
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%04d-%02d-%02dT%02d:%02d:%02d.%03lldZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, ms);
  return buf;
}

FlightLog ParseFlightLog(const std::string& text, const std::string& source) {
  std::istringstream in(text);
  const CsvTable t = ReadCsv(in, source);
  FlightLog log;
  log.source = source;
  Columns c;
  int time_ms = -1, datetime = -1, time_utc = -1;
  if (t.FindColumn("datetime(utc)") >= 0) {
    log.layout = "AirData";
    datetime = t.FindColumn("datetime(utc)");
    time_ms = t.RequireColumn({"time(millisecond)"});
    c.lat = t.RequireColumn({"latitude"});
    c.lon = t.RequireColumn({"longitude"});
    c.height = t.FindColumn("height_above_takeoff(meters)");
    if (c.height < 0) {
      c.height = t.RequireColumn({"height_above_takeoff(feet)", "height_above_takeoff(meters)"});
      c.height_scale = kFeetToMetres;
    }
    c.heading = t.FindColumn("gimbal_heading(degrees)");
    c.pitch = t.FindColumn("gimbal_pitch(degrees)");
    c.roll = t.FindColumn("gimbal_roll(degrees)");
    c.photo = t.FindColumn("isPhoto");
  } else if (t.FindColumn("time_utc") >= 0) {
    log.layout = "geoloc";
    time_utc = t.FindColumn("time_utc");
    c.lat = t.RequireColumn({"lat_deg"});
    c.lon = t.RequireColumn({"lon_deg"});
    c.height = t.RequireColumn({"height_above_takeoff_m"});
    c.heading = t.FindColumn("gimbal_heading_deg");
    c.pitch = t.FindColumn("gimbal_pitch_deg");
    c.roll = t.FindColumn("gimbal_roll_deg");
    c.photo = t.FindColumn("photo");
  } else {
    std::string have;
    for (const std::string& h : t.header) have += (have.empty() ? "" : ", ") + h;
    throw InputError(source, "header", have.substr(0, 200),
                     "not a flight log geoloc knows: expected AirData's columns (datetime(utc), time(millisecond), latitude, longitude, "
                     "height_above_takeoff(feet|meters)) or geoloc's (time_utc, lat_deg, lon_deg, height_above_takeoff_m); see docs/formats/flight-log.md");
  }
  if (t.rows.size() < 2) throw InputError(source, "rows", std::to_string(t.rows.size()), "a flight log needs at least two samples");
  const auto where = [&t](size_t row) { return t.source + ":" + std::to_string(t.line_numbers[row]); };

  // AirData: datetime(utc) is whole seconds (truncated), time(millisecond) counts from the recording's start. Each
  // row bounds the start instant to [datetime - ms, datetime - ms + 1 s); the rows together narrow it to about a
  // sample interval, whose middle is taken.
  double start_lo = -std::numeric_limits<double>::infinity(), start_hi = std::numeric_limits<double>::infinity();
  std::vector<double> ms(t.rows.size(), 0.0);
  if (log.layout == "AirData") {
    for (size_t r = 0; r < t.rows.size(); ++r) {
      double d = 0;
      if (!ParseCivilTime(t.rows[r][static_cast<size_t>(datetime)], &d)) {
        throw InputError(where(r), t.header[static_cast<size_t>(datetime)], t.rows[r][static_cast<size_t>(datetime)], "expected a UTC time YYYY-MM-DD HH:MM:SS");
      }
      ms[r] = t.GetDouble(r, time_ms) / 1000.0;
      start_lo = std::max(start_lo, d - ms[r]);
      start_hi = std::min(start_hi, d + 1.0 - ms[r]);
      if (start_lo >= start_hi) {
        throw InputError(where(r), t.header[static_cast<size_t>(datetime)], t.rows[r][static_cast<size_t>(datetime)],
                         "disagrees with time(millisecond) " + t.rows[r][static_cast<size_t>(time_ms)] +
                             " and the rows before it (the clock jumped): no single start time fits them");
      }
    }
  }
  const double start = 0.5 * (start_lo + start_hi);
  bool previous_photo = false;
  for (size_t r = 0; r < t.rows.size(); ++r) {
    FlightLogSample s;
    if (log.layout == "AirData") {
      s.time_utc_s = start + ms[r];
    } else if (!ParseCivilTime(t.rows[r][static_cast<size_t>(time_utc)], &s.time_utc_s)) {
      throw InputError(where(r), t.header[static_cast<size_t>(time_utc)], t.rows[r][static_cast<size_t>(time_utc)], "expected a UTC time YYYY-MM-DDTHH:MM:SS[.sss]Z");
    }
    s.lat_deg = OptionalNumber(t, r, c.lat);
    s.lon_deg = OptionalNumber(t, r, c.lon);
    CheckRange(t, r, c.lat, s.lat_deg, -90, 90, "latitude");
    CheckRange(t, r, c.lon, s.lon_deg, -180, 180, "longitude");
    // AirData writes 0, 0 before the first fix: no fix.
    if (!std::isfinite(s.lat_deg) || !std::isfinite(s.lon_deg) || (s.lat_deg == 0 && s.lon_deg == 0)) s.lat_deg = s.lon_deg = kNaN;
    s.height_above_takeoff_m = OptionalNumber(t, r, c.height) * c.height_scale;
    s.gimbal_heading_deg = OptionalNumber(t, r, c.heading);
    if (std::isfinite(s.gimbal_heading_deg)) s.gimbal_heading_deg = WrapDeg360(s.gimbal_heading_deg);
    s.gimbal_pitch_deg = OptionalNumber(t, r, c.pitch);
    CheckRange(t, r, c.pitch, s.gimbal_pitch_deg, -180, 180, "gimbal pitch");
    s.gimbal_roll_deg = OptionalNumber(t, r, c.roll);
    CheckRange(t, r, c.roll, s.gimbal_roll_deg, -180, 180, "gimbal roll");
    const double photo = OptionalNumber(t, r, c.photo);
    s.is_photo = std::isfinite(photo) && photo != 0;
    if (s.is_photo && !previous_photo) log.photo_event_times_s.push_back(s.time_utc_s);
    previous_photo = s.is_photo;
    if (!log.samples.empty() && !(s.time_utc_s > log.samples.back().time_utc_s)) {
      throw InputError(where(r), log.layout == "AirData" ? t.header[static_cast<size_t>(time_ms)] : t.header[static_cast<size_t>(time_utc)],
                       t.rows[r][static_cast<size_t>(log.layout == "AirData" ? time_ms : time_utc)], "times must increase from row to row");
    }
    log.samples.push_back(s);
  }
  std::vector<double> dt;
  for (size_t i = 1; i < log.samples.size(); ++i) dt.push_back(log.samples[i].time_utc_s - log.samples[i - 1].time_utc_s);
  std::nth_element(dt.begin(), dt.begin() + static_cast<std::ptrdiff_t>(dt.size() / 2), dt.end());
  log.sample_interval_s = dt[dt.size() / 2];
  return log;
}

FlightLog ReadFlightLog(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "file", path, "cannot open the flight log for reading");
  std::ostringstream text;
  text << in.rdbuf();
  return ParseFlightLog(text.str(), path);
}

void WriteFlightLog(const std::string& path, const FlightLog& log) {
  AtomicFileWriter w(path);
  std::ostream& out = w.stream();
  out << "# geoloc flight log 1.0 (docs/formats/flight-log.md)\n";
  WriteCsvRow(out, {"time_utc", "lat_deg", "lon_deg", "height_above_takeoff_m", "gimbal_heading_deg", "gimbal_pitch_deg", "gimbal_roll_deg", "photo"});
  const auto field = [](double v, int precision) { return std::isfinite(v) ? Num(v, precision) : std::string(); };
  for (const FlightLogSample& s : log.samples) {
    WriteCsvRow(out, {FormatUtcTime(s.time_utc_s), field(s.lat_deg, 9), field(s.lon_deg, 9), field(s.height_above_takeoff_m, 3), field(s.gimbal_heading_deg, 3),
                      field(s.gimbal_pitch_deg, 3), field(s.gimbal_roll_deg, 3), s.is_photo ? "1" : "0"});
  }
  w.Commit();
}

FlightLogState InterpolateFlightLog(const FlightLog& log, double time_utc_s, double max_gap_s) {
  const std::vector<FlightLogSample>& s = log.samples;
  if (s.empty()) throw InputError(log.source, "samples", "0", "the flight log is empty");
  const double first = s.front().time_utc_s, last = s.back().time_utc_s;
  if (!std::isfinite(time_utc_s) || time_utc_s < first - max_gap_s || time_utc_s > last + max_gap_s) {
    throw InputError(log.source, "time", FormatUtcTime(time_utc_s),
                     "the photo was taken outside the log (" + FormatUtcTime(first) + " to " + FormatUtcTime(last) +
                         "): another flight's log, or a wrong UTC offset of the camera clock (--photo-utc-offset)");
  }
  const auto it = std::upper_bound(s.begin(), s.end(), time_utc_s, [](double t, const FlightLogSample& x) { return t < x.time_utc_s; });
  const size_t j = static_cast<size_t>(std::clamp<std::ptrdiff_t>(it - s.begin(), 1, static_cast<std::ptrdiff_t>(s.size()) - 1));
  const FlightLogSample& a = s[j - 1];
  const FlightLogSample& b = s[j];
  const double dt = b.time_utc_s - a.time_utc_s;
  if (dt > max_gap_s) {
    throw InputError(log.source, "time", FormatUtcTime(time_utc_s),
                     "falls in a gap of the log (" + Num(dt, 1) + " s between samples at " + FormatUtcTime(a.time_utc_s) + " and " + FormatUtcTime(b.time_utc_s) +
                         ", at most " + Num(max_gap_s, 1) + " s)");
  }
  // Outside [a, b] (within max_gap_s of an end) the nearest sample's state is held, not extrapolated.
  const double u = std::clamp((time_utc_s - a.time_utc_s) / dt, 0.0, 1.0);
  const auto lerp = [u](double x, double y) { return x + u * (y - x); };
  const auto lerp_angle = [u](double x, double y) { return std::isfinite(x) && std::isfinite(y) ? WrapDeg360(x + u * WrapDeg180(y - x)) : kNaN; };
  FlightLogState st;
  st.interval_s = dt;
  FlightLogSample& r = st.sample;
  r.time_utc_s = time_utc_s;
  r.lat_deg = lerp(a.lat_deg, b.lat_deg);
  r.lon_deg = lerp(a.lon_deg, b.lon_deg);
  r.height_above_takeoff_m = lerp(a.height_above_takeoff_m, b.height_above_takeoff_m);
  r.gimbal_heading_deg = lerp_angle(a.gimbal_heading_deg, b.gimbal_heading_deg);
  r.gimbal_pitch_deg = lerp(a.gimbal_pitch_deg, b.gimbal_pitch_deg);
  r.gimbal_roll_deg = lerp(a.gimbal_roll_deg, b.gimbal_roll_deg);
  r.is_photo = (u < 0.5 ? a : b).is_photo;
  if (std::isfinite(a.lat_deg) && std::isfinite(b.lat_deg)) {
    // Metres per degree on a sphere of the WGS84 mean radius: ample for a speed.
    constexpr double kMetresPerDeg = DegToRad(6371008.8);
    const double north = (b.lat_deg - a.lat_deg) * kMetresPerDeg;
    const double east = (b.lon_deg - a.lon_deg) * kMetresPerDeg * std::cos(DegToRad(a.lat_deg));
    st.horizontal_speed_mps = std::hypot(north, east) / dt;
  }
  if (std::isfinite(a.height_above_takeoff_m) && std::isfinite(b.height_above_takeoff_m)) {
    st.vertical_speed_mps = std::abs(b.height_above_takeoff_m - a.height_above_takeoff_m) / dt;
  }
  if (std::isfinite(a.gimbal_heading_deg) && std::isfinite(b.gimbal_heading_deg)) st.heading_rate_dps = std::abs(WrapDeg180(b.gimbal_heading_deg - a.gimbal_heading_deg)) / dt;
  return st;
}

PhotoCaptureTime PhotoCaptureTimeUtc(const ImageGeoTags& tags, const std::string& path, std::optional<double> utc_offset_h) {
  if (!tags.datetime_original) {
    throw InputError(path, "EXIF DateTimeOriginal", "none", "the photo has no capture time: it cannot be matched to the flight log");
  }
  double local = 0;
  if (!ParseCivilTime(*tags.datetime_original, &local) || std::floor(local) != local) {
    throw InputError(path, "EXIF DateTimeOriginal", *tags.datetime_original, "expected YYYY:MM:DD HH:MM:SS");
  }
  PhotoCaptureTime c;
  c.resolution_s = 1.0;
  if (tags.subsec_time_original && !tags.subsec_time_original->empty()) {
    const std::string& sub = *tags.subsec_time_original;
    if (sub.size() > 9 || sub.find_first_not_of("0123456789") != std::string::npos) {
      throw InputError(path, "EXIF SubSecTimeOriginal", sub, "expected decimal digits (the fraction of the second)");
    }
    c.resolution_s = std::pow(10.0, -static_cast<double>(sub.size()));
    local += std::stod(sub) * c.resolution_s;
  }
  double offset_h = 0;
  if (utc_offset_h) {
    offset_h = *utc_offset_h;
    c.offset_source = "--photo-utc-offset " + Num(offset_h, 2);
  } else if (tags.offset_time_original) {
    int hh = 0, mm = 0;
    char sign = 0;
    const std::string& o = *tags.offset_time_original;
    if (std::sscanf(o.c_str(), "%c%2d:%2d", &sign, &hh, &mm) != 3 || (sign != '+' && sign != '-') || hh > 14 || mm > 59) {
      throw InputError(path, "EXIF OffsetTimeOriginal", o, "expected +HH:MM or -HH:MM");
    }
    offset_h = (sign == '-' ? -1.0 : 1.0) * (hh + mm / 60.0);
    c.offset_source = "OffsetTimeOriginal " + o;
  } else {
    throw InputError(path, "EXIF OffsetTimeOriginal", "none",
                     "the camera clock's time zone is unknown (DateTimeOriginal " + *tags.datetime_original +
                         " is local time, the flight log UTC): give --photo-utc-offset (camera clock minus UTC, hours)");
  }
  c.time_utc_s = local + 0.5 * c.resolution_s - offset_h * 3600.0;
  return c;
}

void FlightLogMatchOptions::Check() const {
  if (utc_offset_h && (!std::isfinite(*utc_offset_h) || std::abs(*utc_offset_h) > 14)) {
    throw InputError("flight log options", "utc_offset_h", Num(*utc_offset_h, 2), "must be in [-14, 14] hours");
  }
  if (!std::isfinite(gps_sigma_m) || gps_sigma_m <= 0) throw InputError("flight log options", "gps_sigma_m", Num(gps_sigma_m), "must be > 0 metres");
  if (!std::isfinite(clock_sigma_s) || clock_sigma_s < 0) throw InputError("flight log options", "clock_sigma_s", Num(clock_sigma_s), "must be >= 0 seconds");
  if (!std::isfinite(max_gap_s) || max_gap_s <= 0) throw InputError("flight log options", "max_gap_s", Num(max_gap_s), "must be > 0 seconds");
}

bool HasOwnPositionTags(const ImageGeoTags& photo) {
  return photo.gps_lat_deg && photo.gps_lon_deg && photo.relative_altitude_m && photo.gimbal_pitch_deg;
}

ImageGeoTags TagsFromFlightLog(const FlightLog& log, const ImageGeoTags& photo, const std::string& path, const FlightLogMatchOptions& options,
                               FlightLogMatch* match) {
  options.Check();
  FlightLogMatch m;
  m.capture = PhotoCaptureTimeUtc(photo, path, options.utc_offset_h);
  // Truncation to the resolution: uniform over it, sigma = resolution / sqrt(12).
  m.time_sigma_s = std::hypot(m.capture.resolution_s / std::sqrt(12.0), options.clock_sigma_s);
  const std::vector<double>& events = log.photo_event_times_s;
  if (!events.empty()) {
    const double t = m.capture.time_utc_s;
    const auto it = std::lower_bound(events.begin(), events.end(), t);
    double nearest = it == events.end() ? events.back() : *it;
    if (it != events.begin() && (it == events.end() || t - *(it - 1) < *it - t)) nearest = *(it - 1);
    m.photo_event_offset_s = nearest - t;
    if (options.use_photo_events) {
      // The shutter lies in (event - interval, event]; the DateTimeOriginal interval, widened by the clock's error
      // and one interval, must hold exactly that one event.
      const double reach = 0.5 * m.capture.resolution_s + 3 * options.clock_sigma_s + log.sample_interval_s;
      const auto first = std::lower_bound(events.begin(), events.end(), t - reach);
      const auto last = std::upper_bound(events.begin(), events.end(), t + reach);
      if (last - first == 1) {
        m.capture.time_utc_s = *first - 0.5 * log.sample_interval_s;
        m.time_sigma_s = log.sample_interval_s / std::sqrt(12.0);
        m.from_photo_event = true;
      } else {
        m.warnings.push_back(std::to_string(last - first) + " photo events of the log within " + Num(reach, 2) + " s of the capture time " +
                             FormatUtcTime(t) + " (one is needed): the DateTimeOriginal instant is used (nearest event " +
                             Num(*m.photo_event_offset_s, 2) + " s away)");
      }
    } else if (std::abs(*m.photo_event_offset_s) > 0.5 * m.capture.resolution_s + 3 * options.clock_sigma_s + log.sample_interval_s) {
      m.warnings.push_back("the log's nearest photo event is " + Num(*m.photo_event_offset_s, 2) + " s from the capture time " + FormatUtcTime(t) +
                           ": is the camera clock (--photo-utc-offset) right?");
    }
  }
  m.state = InterpolateFlightLog(log, m.capture.time_utc_s, options.max_gap_s);
  m.position_sigma_m = m.state.horizontal_speed_mps * m.time_sigma_s;
  m.height_sigma_m = m.state.vertical_speed_mps * m.time_sigma_s;
  m.heading_sigma_deg = m.state.heading_rate_dps * m.time_sigma_s;
  ImageGeoTags t = photo;
  const FlightLogSample& s = m.state.sample;
  if (!(t.gps_lat_deg && t.gps_lon_deg) && std::isfinite(s.lat_deg) && std::isfinite(s.lon_deg)) {
    t.gps_lat_deg = s.lat_deg;
    t.gps_lon_deg = s.lon_deg;
    t.gps_horizontal_error_m = options.gps_sigma_m;  // the photo's own, if any, described no position of the log's
    m.filled.push_back("GPS position");
  }
  if (!t.relative_altitude_m && std::isfinite(s.height_above_takeoff_m)) {
    t.relative_altitude_m = s.height_above_takeoff_m;
    m.filled.push_back("RelativeAltitude");
  }
  if (!t.gimbal_pitch_deg && std::isfinite(s.gimbal_pitch_deg)) {
    t.gimbal_pitch_deg = s.gimbal_pitch_deg;
    t.gimbal_roll_deg = std::isfinite(s.gimbal_roll_deg) ? std::optional<double>(s.gimbal_roll_deg) : std::nullopt;
    t.gimbal_yaw_deg = std::isfinite(s.gimbal_heading_deg) ? std::optional<double>(WrapDeg180(s.gimbal_heading_deg)) : std::nullopt;
    m.filled.push_back("gimbal attitude");
  }
  if (match) *match = m;
  return t;
}

}  // namespace geoloc
