#pragma once
// Drone flight logs (docs/formats/flight-log.md): the aircraft's state sampled in time, read from the CSV that
// AirData exports of a DJI flight record (columns in feet or metres), or from geoloc's own CSV layout. A photo
// without position tags of its own (no EXIF GPS, no DJI XMP) gets them from the log at its capture time.
#include <optional>
#include <string>
#include <vector>

#include "formats/image/exif.h"

namespace geoloc {

// One row of the log. NaN: the column is absent or the row leaves it empty.
struct FlightLogSample {
  double time_utc_s = 0;                // seconds since 1970-01-01 00:00:00 UTC
  double lat_deg = 0, lon_deg = 0;      // WGS84 GPS fix of the aircraft (NaN: no fix)
  double height_above_takeoff_m = 0;    // barometric height above the take-off point, metres
  double gimbal_heading_deg = 0;        // camera heading: true north = 0, clockwise, degrees
  double gimbal_pitch_deg = 0;          // 0 = horizontal, -90 = nadir, degrees
  double gimbal_roll_deg = 0;           // degrees
  bool is_photo = false;                // the row marks a photo taken (AirData isPhoto)
};

struct FlightLog {
  std::string source;                   // file name, for messages
  std::string layout;                   // "AirData" or "geoloc"
  std::vector<FlightLogSample> samples;  // strictly increasing time
  std::vector<double> photo_event_times_s;  // the photo events (rows where is_photo rises from 0 to 1): UTC seconds, increasing
  double sample_interval_s = 0;         // the median time between samples
};

// Reads a flight-log CSV. AirData: time(millisecond), datetime(utc) ("YYYY-MM-DD HH:MM:SS"), latitude, longitude,
// height_above_takeoff(feet|meters), and when present gimbal_heading(degrees), gimbal_pitch(degrees),
// gimbal_roll(degrees), isPhoto; the whole-second datetime and the millisecond counter are combined into a time
// good to a fraction of a sample interval. geoloc: time_utc (ISO 8601, "YYYY-MM-DDTHH:MM:SS.sssZ"), lat_deg,
// lon_deg, height_above_takeoff_m, and optionally gimbal_heading_deg, gimbal_pitch_deg, gimbal_roll_deg, photo.
// Throws InputError naming the file, line, column and value: an unknown layout, a bad number or time, NaN or
// out-of-range coordinates, times not increasing, fewer than two rows.
FlightLog ReadFlightLog(const std::string& path);
// The same from text (`source` names it in messages).
FlightLog ParseFlightLog(const std::string& text, const std::string& source);

// Writes `log` in geoloc's layout (atomically: temp file + rename).
void WriteFlightLog(const std::string& path, const FlightLog& log);

// The log's state at one instant: linear interpolation between the two samples around it (angles on the circle),
// with the rates between them (what a capture-time error turns into).
struct FlightLogState {
  FlightLogSample sample;               // interpolated (time_utc_s = the instant asked for)
  double horizontal_speed_mps = 0;      // between the two samples
  double vertical_speed_mps = 0;
  double heading_rate_dps = 0;          // gimbal heading, degrees per second
  double interval_s = 0;                // the two samples' distance in time
};
// Throws InputError naming the log and the time when it lies outside the log (more than `max_gap_s` beyond either
// end) or between two samples more than `max_gap_s` apart.
FlightLogState InterpolateFlightLog(const FlightLog& log, double time_utc_s, double max_gap_s = 2.0);

// "YYYY-MM-DDTHH:MM:SS.sssZ" of a UTC time (seconds since 1970), milliseconds.
std::string FormatUtcTime(double time_utc_s);

// The capture instant of a photo in UTC from its EXIF DateTimeOriginal (the camera's clock, local time),
// SubSecTimeOriginal and OffsetTimeOriginal, or `utc_offset_h` (camera clock minus UTC, hours) when given, which
// wins. DateTimeOriginal truncates to its resolution (1 s, or SubSecTime's digits): the instant is the middle of
// that interval, `resolution_s` its width.
struct PhotoCaptureTime {
  double time_utc_s = 0;
  double resolution_s = 1;
  std::string offset_source;            // "OffsetTimeOriginal +02:00" or "--photo-utc-offset 2"
};
// Throws InputError naming `path` when DateTimeOriginal is missing or malformed, or no UTC offset is known.
PhotoCaptureTime PhotoCaptureTimeUtc(const ImageGeoTags& tags, const std::string& path, std::optional<double> utc_offset_h);

// What a flight log gives a photo: the tags it lacks, filled from the log at its capture time (its own tags win,
// field by field: GPS position, XMP RelativeAltitude, gimbal attitude), and how uncertain the timing makes them.
struct FlightLogMatchOptions {
  std::optional<double> utc_offset_h;   // camera clock minus UTC, hours (none: the photo's OffsetTimeOriginal)
  double gps_sigma_m = 5.0;             // 1-sigma horizontal error of the log's GPS fixes, metres (AirData states none)
  double clock_sigma_s = 0.1;           // 1-sigma error of the camera clock against the log's, seconds
  double max_gap_s = 2.0;               // see InterpolateFlightLog
  // Take the capture instant from the log's photo event (AirData isPhoto: the first sample at or after the
  // shutter) when exactly one lies inside the photo's DateTimeOriginal interval (widened by 3 clock sigmas and a
  // sample interval): the shot is then known to a sample interval instead of a second. Otherwise the
  // DateTimeOriginal instant stays, with a warning.
  bool use_photo_events = false;
  void Check() const;                   // throws InputError naming the bad field
};
struct FlightLogMatch {
  PhotoCaptureTime capture;
  FlightLogState state;
  double time_sigma_s = 0;              // capture instant's 1-sigma: resolution / sqrt(12) and the clock's
  double position_sigma_m = 0;          // horizontal_speed x time_sigma: what the timing adds to the GPS error
  double height_sigma_m = 0;            // vertical_speed x time_sigma
  double heading_sigma_deg = 0;         // heading_rate x time_sigma
  std::vector<std::string> filled;      // tag names taken from the log ("GPS position", "RelativeAltitude", "gimbal attitude")
  std::optional<double> photo_event_offset_s;  // the nearest photo event minus the DateTimeOriginal instant (none: the log has none)
  bool from_photo_event = false;        // the instant is the photo event's (use_photo_events)
  std::vector<std::string> warnings;
};
ImageGeoTags TagsFromFlightLog(const FlightLog& log, const ImageGeoTags& photo, const std::string& path,
                               const FlightLogMatchOptions& options, FlightLogMatch* match);
// True when the photo has its own GPS position, RelativeAltitude and gimbal pitch: a log has nothing to add (such
// a photo is not matched to it, and needs no capture time).
bool HasOwnPositionTags(const ImageGeoTags& photo);

}  // namespace geoloc
