#include "handeye/io/pose_file.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string_view>
#include <utility>

#include <yaml-cpp/yaml.h>

#include "handeye/core/lie.h"

namespace handeye::io {
namespace {

// Quaternions farther than this from unit norm are rejected rather than renormalised: that is
// wrong data (a shifted column, a truncated value), not rounding in the writer.
constexpr double kQuaternionNormTol = 1e-3;
constexpr int kTextFields = 8;
constexpr const char* kTextFieldNames[kTextFields] = {"timestamp", "tx", "ty", "tz",
                                                      "qx",        "qy", "qz", "qw"};
constexpr int kVispRows = 6;
constexpr int kVispTranslationRows = 3;  // tx ty tz, then the theta-u vector
constexpr const char* kVispRowNames[kVispRows] = {"tx", "ty", "tz", "tux", "tuy", "tuz"};
constexpr int kStampField = 0;
constexpr int kFirstTranslationField = 1;
constexpr int kFirstQuaternionField = 4;
constexpr int kMicrosecondDigits = 6;
constexpr int64_t kVispMicrosecondsPerIndex = 1'000'000;
constexpr std::string_view kUtf8Bom = "\xEF\xBB\xBF";

class ProblemList {
 public:
  void Add(const std::string& path, int line, std::string reason) {
    problems_.push_back({path, line, std::move(reason)});
  }
  size_t size() const { return problems_.size(); }
  void ThrowIfAny() {
    if (!problems_.empty()) throw InputError(std::move(problems_));
  }

 private:
  std::vector<InputProblem> problems_;
};

std::string JoinProblems(const std::vector<InputProblem>& problems) {
  std::string text;
  for (const InputProblem& p : problems) {
    if (!text.empty()) text += '\n';
    text += p.ToString();
  }
  return text;
}

std::string_view Trim(std::string_view s) {
  const char* kSpace = " \t\r\n\f\v";
  const size_t begin = s.find_first_not_of(kSpace);
  if (begin == std::string_view::npos) return {};
  const size_t end = s.find_last_not_of(kSpace);
  return s.substr(begin, end - begin + 1);
}

// Locale-independent, whole-field parse; accepts a leading '+', which from_chars does not.
bool ParseDouble(std::string_view text, double* value) {
  if (!text.empty() && text.front() == '+') text.remove_prefix(1);
  if (text.empty()) return false;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), *value);
  return ec == std::errc() && end == text.data() + text.size();
}

bool ReadText(const std::string& path, std::string* text, std::string* error) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    *error = "cannot read: is a directory";
    return false;
  }
  errno = 0;
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    *error = std::string("cannot open: ") + (errno != 0 ? std::strerror(errno) : "unknown error");
    return false;
  }
  std::ostringstream content;
  content << in.rdbuf();
  if (in.bad()) {
    *error = "read error";
    return false;
  }
  *text = content.str();
  // Windows editors start UTF-8 text with a byte-order mark; it carries no content.
  if (std::string_view(*text).substr(0, kUtf8Bom.size()) == kUtf8Bom) {
    text->erase(0, kUtf8Bom.size());
  }
  const std::string_view head = std::string_view(*text).substr(0, 2);
  if (head == "\xFF\xFE" || head == "\xFE\xFF") {
    *error = std::string("UTF-16 text (byte-order mark ") +
             (head == "\xFF\xFE" ? "FF FE" : "FE FF") + "); save the file as UTF-8";
    return false;
  }
  return true;
}

// Lines without their terminator, numbered from 1 by their position in the vector.
std::vector<std::string_view> SplitLines(std::string_view text) {
  std::vector<std::string_view> lines;
  size_t start = 0;
  while (start < text.size()) {
    const size_t end = text.find('\n', start);
    if (end == std::string_view::npos) {
      lines.push_back(text.substr(start));
      break;
    }
    lines.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  return lines;
}

bool IsSkipped(std::string_view trimmed) { return trimmed.empty() || trimmed.front() == '#'; }

std::vector<std::string_view> SplitFields(std::string_view line, PoseFormat format) {
  std::vector<std::string_view> fields;
  fields.reserve(kTextFields);
  if (format == PoseFormat::kCsv) {
    size_t start = 0;
    while (true) {
      const size_t comma = line.find(',', start);
      fields.push_back(Trim(line.substr(start, comma - start)));
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    return fields;
  }
  const auto blank = [](char c) { return c == ' ' || c == '\t'; };
  size_t i = 0;
  while (true) {
    while (i < line.size() && blank(line[i])) ++i;
    if (i == line.size()) return fields;
    const size_t start = i;
    while (i < line.size() && !blank(line[i])) ++i;
    fields.push_back(line.substr(start, i - start));
  }
}

std::string FormatNumber(double value) {
  std::ostringstream os;
  os.precision(17);
  os << value;
  return os.str();
}

// Why a finite value is refused as absurd, or nullopt when it is not. `text` is the value as
// written. Translations have the documented bound; any other value only has to keep its
// square finite, since the solvers sum squares of everything.
std::optional<std::string> AbsurdValue(double value, bool translation, std::string_view text) {
  if (translation && std::abs(value) > kMaxAbsTranslation) {
    return "'" + std::string(text) + "' is beyond the bound of 1e10 on a translation component";
  }
  if (!std::isfinite(value * value)) {
    return "'" + std::string(text) + "' is too large (its square overflows a double)";
  }
  return std::nullopt;
}

enum class StampParse { kOk, kSyntax, kOutOfRange };

// Converts decimal seconds, "[+-]digits[.digits][(e|E)[+-]digits]", to microseconds exactly,
// rounding half away from zero. Going through a double would blur stamps since the epoch
// (1.5e9 s) by about 0.25 us before the rounding, enough to round a half the wrong way.
StampParse ParseStampUtime(std::string_view text, int64_t* utime) {
  const auto is_digit = [](char c) { return c >= '0' && c <= '9'; };
  size_t i = 0;
  bool negative = false;
  if (i < text.size() && (text[i] == '+' || text[i] == '-')) negative = text[i++] == '-';
  std::string digits;  // significant digits, without leading zeros
  int64_t exponent = 0;  // the value is digits * 10^exponent seconds
  bool any_digit = false;
  bool point = false;
  for (; i < text.size(); ++i) {
    if (text[i] == '.' && !point) {
      point = true;
      continue;
    }
    if (!is_digit(text[i])) break;
    any_digit = true;
    if (point) --exponent;
    if (!digits.empty() || text[i] != '0') digits += text[i];
  }
  if (!any_digit) return StampParse::kSyntax;
  if (i < text.size() && (text[i] == 'e' || text[i] == 'E')) {
    ++i;
    bool exponent_negative = false;
    if (i < text.size() && (text[i] == '+' || text[i] == '-')) exponent_negative = text[i++] == '-';
    if (i == text.size() || !is_digit(text[i])) return StampParse::kSyntax;
    // Capped far beyond any stamp, so that the sum below cannot overflow.
    constexpr int64_t kExponentCap = 1'000'000;
    int64_t written = 0;
    for (; i < text.size() && is_digit(text[i]); ++i) {
      written = std::min(written * 10 + (text[i] - '0'), kExponentCap);
    }
    exponent += exponent_negative ? -written : written;
  }
  if (i != text.size()) return StampParse::kSyntax;
  if (digits.empty()) {
    *utime = 0;
    return StampParse::kOk;
  }
  // digits * 10^shift microseconds: the integer part keeps `kept` digits (padded with zeros
  // when shift > 0), the first digit dropped decides the rounding.
  const int64_t shift = exponent + kMicrosecondDigits;
  const int64_t kept = static_cast<int64_t>(digits.size()) + shift;
  constexpr int64_t kUint64Digits = 19;  // every 19-digit number fits a uint64_t
  if (kept > kUint64Digits) return StampParse::kOutOfRange;
  uint64_t magnitude = 0;
  for (int64_t k = 0; k < kept; ++k) {
    const size_t index = static_cast<size_t>(k);
    magnitude = magnitude * 10 + (index < digits.size() ? digits[index] - '0' : 0);
  }
  if (kept >= 0 && kept < static_cast<int64_t>(digits.size()) &&
      digits[static_cast<size_t>(kept)] >= '5') {
    ++magnitude;
  }
  if (magnitude > static_cast<uint64_t>(kMaxAbsUtime)) return StampParse::kOutOfRange;
  *utime = negative ? -static_cast<int64_t>(magnitude) : static_cast<int64_t>(magnitude);
  return StampParse::kOk;
}

struct TextPose {
  int line = 0;
  std::string stamp_text;
  // tx ty tz qx qy qz qw as parsed: two rows repeat each other when these are equal.
  std::array<double, kTextFields - 1> numbers{};
  StampedPose pose;
};

// Parses field k of a text line into *value (and, for the stamp, *utime); returns why it is
// refused, or nullopt.
std::optional<std::string> FieldProblem(int k, std::string_view text, double* value,
                                        int64_t* utime) {
  const auto quoted = [text] { return "'" + std::string(text) + "'"; };
  if (!ParseDouble(text, value)) return "cannot parse " + quoted() + " as a number";
  if (!std::isfinite(*value)) return quoted() + " is not a finite number";
  if (k != kStampField) return AbsurdValue(*value, k < kFirstQuaternionField, text);
  switch (ParseStampUtime(text, utime)) {
    case StampParse::kOk: return std::nullopt;
    case StampParse::kSyntax: return "cannot parse " + quoted() + " as a number";
    case StampParse::kOutOfRange: break;
  }
  return quoted() + " s is out of range (beyond 2^62 us, about 146,000 years, from 0)";
}

// Parses one data line; adds its problems and returns nullopt when it has any.
std::optional<TextPose> ParseTextLine(const std::string& path, int line_number,
                                      std::string_view line, PoseFormat format,
                                      ProblemList* problems) {
  const std::vector<std::string_view> fields = SplitFields(line, format);
  if (static_cast<int>(fields.size()) != kTextFields) {
    problems->Add(path, line_number,
                  "expected 8 fields (timestamp tx ty tz qx qy qz qw), found " +
                      std::to_string(fields.size()));
    return std::nullopt;
  }
  double values[kTextFields];
  int64_t utime = 0;
  bool ok = true;
  bool quaternion_ok = true;  // every component valid, so that its norm means something
  for (int k = 0; k < kTextFields; ++k) {
    const std::optional<std::string> problem = FieldProblem(k, fields[k], &values[k], &utime);
    if (!problem) continue;
    problems->Add(path, line_number, std::string("field ") + kTextFieldNames[k] + ": " + *problem);
    ok = false;
    if (k >= kFirstQuaternionField) quaternion_ok = false;
  }
  if (!quaternion_ok) return std::nullopt;

  Eigen::Quaterniond q(values[7], values[4], values[5], values[6]);
  const double norm = q.norm();
  if (std::abs(norm - 1.0) > kQuaternionNormTol) {
    problems->Add(path, line_number,
                  "quaternion (qx qy qz qw) has norm " + FormatNumber(norm) +
                      ", more than 1e-3 from 1");
    ok = false;
  }
  if (!ok) return std::nullopt;

  TextPose parsed;
  parsed.line = line_number;
  parsed.stamp_text = std::string(fields[kStampField]);
  std::copy(values + kFirstTranslationField, values + kTextFields, parsed.numbers.begin());
  parsed.pose.utime = utime;
  parsed.pose.T.linear() = q.normalized().toRotationMatrix();
  parsed.pose.T.translation() = Eigen::Vector3d(values[1], values[2], values[3]);
  return parsed;
}

// A row whose stamp is not after the previous kept row's: a repeat to drop (true), or a
// problem to report (false).
bool IsRepeat(const std::string& path, const TextPose& row, const TextPose& previous,
              ProblemList* problems) {
  const std::string where = " on line " + std::to_string(previous.line);
  if (row.pose.utime < previous.pose.utime) {
    problems->Add(path, row.line,
                  "timestamps not sorted: " + row.stamp_text + " s is earlier than " +
                      previous.stamp_text + " s" + where);
    return false;
  }
  if (row.numbers == previous.numbers) return true;
  problems->Add(path, row.line,
                "duplicate timestamp " + row.stamp_text + " s with a different pose (same " +
                    "microsecond as " + previous.stamp_text + " s" + where + ")");
  return false;
}

std::string DuplicateWarning(const std::string& path, const std::vector<int>& lines,
                             int first_original_line) {
  const size_t n = lines.size();
  return path + ": " + std::to_string(n) + " exact duplicate row" + (n == 1 ? "" : "s") +
         " dropped (same stamp to the microsecond and same pose as the row before; " +
         (n == 1 ? "line " : "first at line ") + std::to_string(lines.front()) +
         ", repeating line " + std::to_string(first_original_line) + ")";
}

std::vector<StampedPose> ReadTextPoses(const std::string& path, PoseFormat format,
                                       PoseFileStats* stats) {
  ProblemList problems;
  std::string text;
  std::string error;
  if (!ReadText(path, &text, &error)) {
    problems.Add(path, 0, error);
    problems.ThrowIfAny();
  }
  std::vector<StampedPose> poses;
  std::optional<TextPose> previous;
  std::vector<int> duplicate_lines;
  int first_original_line = 0;
  bool first_content_line = true;
  int data_lines = 0;
  const std::vector<std::string_view> lines = SplitLines(text);
  for (size_t i = 0; i < lines.size(); ++i) {
    const int line_number = static_cast<int>(i) + 1;
    const std::string_view line = Trim(lines[i]);
    if (IsSkipped(line)) continue;
    if (first_content_line) {
      first_content_line = false;
      double unused;
      if (format == PoseFormat::kCsv && !ParseDouble(SplitFields(line, format).front(), &unused)) {
        continue;  // header, e.g. "time, x, y, z, q_x, q_y, q_z, q_w"
      }
    }
    ++data_lines;
    std::optional<TextPose> parsed = ParseTextLine(path, line_number, line, format, &problems);
    if (!parsed) continue;
    if (previous && parsed->pose.utime <= previous->pose.utime) {
      if (IsRepeat(path, *parsed, *previous, &problems)) {
        if (duplicate_lines.empty()) first_original_line = previous->line;
        duplicate_lines.push_back(line_number);
      }
      continue;
    }
    poses.push_back(parsed->pose);
    previous = std::move(parsed);
  }
  if (data_lines == 0) problems.Add(path, 0, "no data lines (empty file)");
  problems.ThrowIfAny();
  if (stats != nullptr) {
    *stats = PoseFileStats();
    stats->duplicates_dropped = static_cast<int>(duplicate_lines.size());
    if (!duplicate_lines.empty()) {
      stats->warnings.push_back(DuplicateWarning(path, duplicate_lines, first_original_line));
    }
    stats->duplicate_lines = std::move(duplicate_lines);
  }
  return poses;
}

// A printf pattern with one integer conversion, %d or %0Nd (N up to 99).
struct IndexPattern {
  std::string prefix;
  std::string suffix;
  int width = 0;  // zero-padded to this many digits; 0 means no padding

  std::string Format(int index) const {
    std::string digits = std::to_string(index);
    if (static_cast<int>(digits.size()) < width) {
      digits.insert(0, static_cast<size_t>(width) - digits.size(), '0');
    }
    return prefix + digits + suffix;
  }
};

// The number of %d / %0Nd conversions in `pattern`, and the pattern when there is exactly one
// and no other '%'.
int CountConversions(const std::string& pattern, std::optional<IndexPattern>* parsed) {
  int conversions = 0;
  bool other_percent = false;
  IndexPattern result;
  size_t pos = pattern.find('%');
  while (pos != std::string::npos) {
    size_t end = pos + 1;
    const bool zero = end < pattern.size() && pattern[end] == '0';
    if (zero) ++end;
    const size_t digits_begin = end;
    while (end < pattern.size() && std::isdigit(static_cast<unsigned char>(pattern[end]))) ++end;
    const bool has_width = end > digits_begin;
    // %0Nd needs both the 0 flag and a width of one or two digits; %d neither.
    if (end < pattern.size() && pattern[end] == 'd' && zero == has_width &&
        end - digits_begin <= 2) {
      ++conversions;
      result.prefix = pattern.substr(0, pos);
      result.suffix = pattern.substr(end + 1);
      result.width = has_width ? std::stoi(pattern.substr(digits_begin, end - digits_begin)) : 0;
    } else {
      other_percent = true;
      end = pos;
    }
    pos = pattern.find('%', end + 1);
  }
  if (parsed != nullptr && conversions == 1 && !other_percent) *parsed = result;
  return conversions;
}

int LineOf(const YAML::Node& node) { return node.Mark().line >= 0 ? node.Mark().line + 1 : 0; }

// Checks an optional `rows:` / `cols:` key of a ViSP array against its expected value.
void CheckDimension(const std::string& path, const YAML::Node& root, const char* key,
                    int expected, ProblemList* problems) {
  const YAML::Node node = root[key];
  if (!node) return;
  double value = 0.0;
  if (!node.IsScalar() || !ParseDouble(Trim(node.Scalar()), &value) ||
      value != static_cast<double>(expected)) {
    problems->Add(path, LineOf(node),
                  std::string(key) + ": expected " + std::to_string(expected) +
                      " for a vpPoseVector");
  }
}

std::optional<StampedPose> ParseVispFile(const std::string& path, const std::string& text,
                                         ProblemList* problems) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    problems->Add(path, e.mark.line >= 0 ? e.mark.line + 1 : 0, "invalid YAML: " + e.msg);
    return std::nullopt;
  }
  if (root.IsNull()) {
    problems->Add(path, 0, "empty file (expected a ViSP vpPoseVector with a data: key)");
    return std::nullopt;
  }
  if (!root.IsMap() || !root["data"]) {
    problems->Add(path, LineOf(root), "expected a ViSP vpPoseVector with a data: key");
    return std::nullopt;
  }
  const size_t problems_before = problems->size();
  CheckDimension(path, root, "rows", kVispRows, problems);
  CheckDimension(path, root, "cols", 1, problems);
  const YAML::Node data = root["data"];
  if (!data.IsSequence() || static_cast<int>(data.size()) != kVispRows) {
    const std::string found = data.IsSequence() ? std::to_string(data.size()) + " rows" : "no list";
    problems->Add(path, LineOf(data),
                  "data: expected 6 rows [tx], [ty], [tz], [tux], [tuy], [tuz], found " + found);
    return std::nullopt;
  }
  double values[kVispRows];
  for (int k = 0; k < kVispRows; ++k) {
    const YAML::Node row = data[k];
    const std::string name = std::string("data row ") + std::to_string(k + 1) + " (" +
                             kVispRowNames[k] + ")";
    // saveYAML writes one-element lists; a bare number is accepted too.
    YAML::Node cell = row;
    if (row.IsSequence()) {
      if (row.size() != 1) {
        problems->Add(path, LineOf(row),
                      name + ": expected one value, found " + std::to_string(row.size()));
        continue;
      }
      cell = row[0];
    }
    if (!cell.IsScalar()) {
      problems->Add(path, LineOf(row), name + ": expected a number");
    } else if (!ParseDouble(Trim(cell.Scalar()), &values[k])) {
      problems->Add(path, LineOf(cell),
                    name + ": cannot parse '" + cell.Scalar() + "' as a number");
    } else if (!std::isfinite(values[k])) {
      problems->Add(path, LineOf(cell), name + ": '" + cell.Scalar() + "' is not a finite number");
    } else if (const std::optional<std::string> why =
                   AbsurdValue(values[k], k < kVispTranslationRows, cell.Scalar())) {
      problems->Add(path, LineOf(cell), name + ": " + *why);
    }
  }
  if (problems->size() != problems_before) return std::nullopt;
  StampedPose pose;
  pose.T = core::MakeIsometry(Eigen::Vector3d(values[3], values[4], values[5]),
                              Eigen::Vector3d(values[0], values[1], values[2]));
  return pose;
}

std::vector<StampedPose> ReadVispPoses(const std::string& pattern) {
  ProblemList problems;
  std::optional<IndexPattern> index_pattern;
  CountConversions(pattern, &index_pattern);
  if (!index_pattern) {
    problems.Add(pattern, 0,
                 "a ViSP pose pattern needs exactly one %d (or %0Nd) and no other %");
    problems.ThrowIfAny();
  }
  const auto exists = [](const std::string& p) {
    std::error_code ec;
    return std::filesystem::exists(p, ec);
  };
  int first = 0;
  if (!exists(index_pattern->Format(0))) first = 1;
  if (!exists(index_pattern->Format(first))) {
    problems.Add(pattern, 0,
                 "no file matches the pattern (looked for " + index_pattern->Format(0) + " and " +
                     index_pattern->Format(1) + ")");
    problems.ThrowIfAny();
  }
  std::vector<StampedPose> poses;
  for (int index = first; exists(index_pattern->Format(index)); ++index) {
    const std::string path = index_pattern->Format(index);
    std::string text;
    std::string error;
    if (!ReadText(path, &text, &error)) {
      problems.Add(path, 0, error);
      continue;
    }
    std::optional<StampedPose> pose = ParseVispFile(path, text, &problems);
    if (!pose) continue;
    pose->utime = static_cast<int64_t>(index) * kVispMicrosecondsPerIndex;
    poses.push_back(*pose);
  }
  problems.ThrowIfAny();
  return poses;
}

}  // namespace

std::string InputProblem::ToString() const {
  if (line <= 0) return path + ": " + reason;
  return path + ":" + std::to_string(line) + ": " + reason;
}

InputError::InputError(std::vector<InputProblem> problems)
    : Error(ErrorKind::kBadInput, JoinProblems(problems)), problems_(std::move(problems)) {}

const char* ToString(PoseFormat format) {
  switch (format) {
    case PoseFormat::kAuto: return "auto";
    case PoseFormat::kTum: return "tum";
    case PoseFormat::kCsv: return "csv";
    case PoseFormat::kVispYaml: return "visp-yaml";
  }
  return "unknown";
}

PoseFormat ParsePoseFormat(const std::string& name) {
  for (PoseFormat format :
       {PoseFormat::kAuto, PoseFormat::kTum, PoseFormat::kCsv, PoseFormat::kVispYaml}) {
    if (name == ToString(format)) return format;
  }
  throw std::invalid_argument("unknown pose format '" + name +
                              "' (expected auto, tum, csv or visp-yaml)");
}

PoseFormat DetectPoseFormat(const std::string& path) {
  if (CountConversions(path, nullptr) > 0) return PoseFormat::kVispYaml;
  std::string text;
  std::string error;
  if (!ReadText(path, &text, &error)) return PoseFormat::kTum;
  for (std::string_view line : SplitLines(text)) {
    line = Trim(line);
    if (IsSkipped(line)) continue;
    return line.find(',') != std::string_view::npos ? PoseFormat::kCsv : PoseFormat::kTum;
  }
  return PoseFormat::kTum;
}

std::vector<StampedPose> ReadPoseFile(const std::string& path, PoseFormat format,
                                      PoseFileStats* stats) {
  if (format == PoseFormat::kAuto) format = DetectPoseFormat(path);
  if (format != PoseFormat::kVispYaml) return ReadTextPoses(path, format, stats);
  std::vector<StampedPose> poses = ReadVispPoses(path);
  // The index is the stamp: nothing to drop.
  if (stats != nullptr) *stats = PoseFileStats();
  return poses;
}

std::string FormatTum(const std::vector<StampedPose>& poses, const std::string& comment) {
  std::string out = "# " + comment + "\n# timestamp tx ty tz qx qy qz qw\n";
  char line[512];
  for (const StampedPose& p : poses) {
    const Eigen::Quaterniond q(p.T.linear());
    const Eigen::Vector3d t = p.T.translation();
    const long long sec = static_cast<long long>(p.utime / 1000000);
    const long long usec = static_cast<long long>(p.utime % 1000000);
    std::snprintf(line, sizeof(line), "%s%lld.%06lld %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n",
                  p.utime < 0 ? "-" : "", std::llabs(sec), std::llabs(usec), t.x(), t.y(), t.z(),
                  q.x(), q.y(), q.z(), q.w());
    out += line;
  }
  return out;
}

}  // namespace handeye::io
