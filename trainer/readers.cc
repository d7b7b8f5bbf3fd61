#include "trainer/readers.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <set>
#include <sstream>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/status.h"

namespace dcm::trainer {
namespace {

// A text file read line by line, producing "file:line: ..." errors.
class LineReader {
 public:
  explicit LineReader(std::string path) : path_(std::move(path)), in_(path_) {}

  bool is_open() const { return in_.is_open(); }

  // Reads the next line; false at end of file.
  bool Next(std::string* line) {
    if (!std::getline(in_, *line)) return false;
    ++line_no_;
    if (!line->empty() && line->back() == '\r') line->pop_back();
    return true;
  }

  // Reads the next line that is not blank; false at end of file.
  bool NextNonBlank(std::string* line) {
    while (Next(line)) {
      if (line->find_first_not_of(" \t") != std::string::npos) return true;
    }
    return false;
  }

  absl::Status Error(const std::string& what) const {
    return absl::InvalidArgumentError(
        absl::StrCat(path_, ":", line_no_, ": ", what));
  }
  absl::Status EndOfFile(const std::string& expected) const {
    return absl::InvalidArgumentError(absl::StrCat(
        path_, ":", line_no_, ": unexpected end of file, expected ", expected));
  }

 private:
  const std::string path_;
  std::ifstream in_;
  int line_no_ = 0;
};

// Parses `token` as a whole number token into `value`. Returns false if it is
// not a number at all; `finite` tells whether it is a usable finite value.
bool ParseNumber(const std::string& token, double* value, bool* finite) {
  char* end = nullptr;
  errno = 0;
  *value = std::strtod(token.c_str(), &end);
  if (end == token.c_str() || *end != '\0') return false;
  *finite = std::isfinite(*value) && errno != ERANGE;
  return true;
}

// Parses the whitespace-separated numbers of `line`. With `comment_allowed`
// parsing stops at the first token that is not a number (the rest is a
// comment) and at least `count` numbers are required, the first `count`
// returned; without it the line must hold exactly `count` numbers.
absl::StatusOr<std::vector<double>> Numbers(const LineReader& reader,
                                            const std::string& line,
                                            size_t count,
                                            const std::string& what,
                                            bool comment_allowed) {
  std::istringstream fields(line);
  std::vector<double> values;
  std::string token;
  while ((!comment_allowed || values.size() < count) && fields >> token) {
    double v = 0;
    bool finite = false;
    const bool number = ParseNumber(token, &v, &finite);
    if (!number && comment_allowed) break;
    if (!number || !finite) {
      return reader.Error(absl::StrCat("not a finite number: '", token, "'"));
    }
    values.push_back(v);
  }
  if (comment_allowed && values.size() < count) {
    return reader.Error(absl::StrCat("expected ", count, " numbers (", what,
                                     "), found ", values.size(), ": '", line,
                                     "'"));
  }
  if (!comment_allowed && values.size() != count) {
    return reader.Error(absl::StrCat("expected ", count, " columns (", what,
                                     "), found ", values.size()));
  }
  return values;
}

absl::StatusOr<std::vector<double>> LeadingNumbers(const LineReader& reader,
                                                   const std::string& line,
                                                   size_t count,
                                                   const std::string& what) {
  return Numbers(reader, line, count, what, /*comment_allowed=*/true);
}

absl::StatusOr<std::vector<double>> ExactNumbers(const LineReader& reader,
                                                 const std::string& line,
                                                 size_t count,
                                                 const std::string& what) {
  return Numbers(reader, line, count, what, /*comment_allowed=*/false);
}

absl::StatusOr<int64_t> Integral(const LineReader& reader, double v,
                                 const std::string& what) {
  if (std::abs(v - std::round(v)) > 1e-6 || std::abs(v) > 1e15) {
    return reader.Error(absl::StrCat(what, " must be an integer, got ", v));
  }
  return static_cast<int64_t>(std::llround(v));
}

// Shared body of the two "one row per (frame, agent)" formats.
absl::StatusOr<std::vector<Record>> ReadRows(const std::string& path,
                                             size_t columns,
                                             const std::string& layout,
                                             int x_col, int y_col) {
  LineReader reader(path);
  if (!reader.is_open())
    return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  std::vector<Record> records;
  std::set<std::pair<int64_t, int64_t>> seen;
  std::string line;
  while (reader.NextNonBlank(&line)) {
    ASSIGN_OR_RETURN(const std::vector<double> v,
                     ExactNumbers(reader, line, columns, layout));
    Record r;
    ASSIGN_OR_RETURN(r.frame, Integral(reader, v[0], "frame"));
    ASSIGN_OR_RETURN(r.agent, Integral(reader, v[1], "pedestrian id"));
    r.position = {v[x_col], v[y_col]};
    if (!seen.insert({r.frame, r.agent}).second) {
      return reader.Error(absl::StrCat("pedestrian ", r.agent,
                                       " appears twice in frame ", r.frame));
    }
    records.push_back(r);
  }
  if (records.empty())
    return absl::InvalidArgumentError(absl::StrCat(path, ": no rows"));
  return records;
}

// Reads a "<count> - comment" header line.
absl::StatusOr<int64_t> CountLine(LineReader& reader, const std::string& what) {
  std::string line;
  if (!reader.NextNonBlank(&line)) return reader.EndOfFile(what);
  ASSIGN_OR_RETURN(const std::vector<double> v,
                   LeadingNumbers(reader, line, 1, what));
  ASSIGN_OR_RETURN(const int64_t n, Integral(reader, v[0], what));
  if (n < 0) return reader.Error(absl::StrCat(what, " must not be negative"));
  return n;
}

absl::StatusOr<std::vector<double>> NumbersLine(LineReader& reader,
                                                size_t count,
                                                const std::string& what) {
  std::string line;
  if (!reader.NextNonBlank(&line)) return reader.EndOfFile(what);
  return LeadingNumbers(reader, line, count, what);
}

}  // namespace

absl::StatusOr<std::vector<Record>> ReadEwapObsmat(const std::string& path) {
  return ReadRows(path, 8, "frame ped x z y vx vz vy", 2, 4);
}

absl::StatusOr<std::vector<Record>> ReadSganText(const std::string& path) {
  return ReadRows(path, 4, "frame ped x y", 2, 3);
}

absl::StatusOr<VspFile> ReadVsp(const std::string& path) {
  LineReader reader(path);
  if (!reader.is_open())
    return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  VspFile vsp;
  ASSIGN_OR_RETURN(const int64_t num_splines,
                   CountLine(reader, "the number of splines"));
  if (num_splines == 0) return reader.Error("the file declares no splines");
  for (int64_t s = 0; s < num_splines; ++s) {
    ASSIGN_OR_RETURN(const int64_t k,
                     CountLine(reader, "the number of control points"));
    if (k == 0)
      return reader.Error(
          absl::StrCat("spline ", s + 1, " has no control points"));
    // Grown as points are read, never reserved from the declared count: a
    // file may declare billions it does not hold (found by the fuzzer).
    std::vector<VspFile::ControlPoint> spline;
    for (int64_t i = 0; i < k; ++i) {
      ASSIGN_OR_RETURN(const std::vector<double> v,
                       NumbersLine(reader, 4, "control point: x y frame gaze"));
      VspFile::ControlPoint p;
      p.x = v[0];
      p.y = v[1];
      ASSIGN_OR_RETURN(p.frame, Integral(reader, v[2], "control point frame"));
      p.gaze = v[3];
      if (!spline.empty() && p.frame <= spline.back().frame) {
        return reader.Error(
            absl::StrCat("spline ", s + 1, ": control point frame ", p.frame,
                         " does not follow ", spline.back().frame));
      }
      spline.push_back(p);
    }
    vsp.splines.push_back(std::move(spline));
  }
  // Optional trailer: line obstacles, then cylinder obstacles.
  std::string line;
  if (!reader.NextNonBlank(&line)) return vsp;
  {
    ASSIGN_OR_RETURN(
        const std::vector<double> v,
        LeadingNumbers(reader, line, 1, "the number of line obstacles"));
    if (line.find("line obstacles") == std::string::npos) {
      return reader.Error(
          absl::StrCat("expected '<n> - number of line obstacles' after the ",
                       num_splines, " declared splines, got '", line, "'"));
    }
    ASSIGN_OR_RETURN(const int64_t n,
                     Integral(reader, v[0], "the number of line obstacles"));
    for (int64_t i = 0; i < n; ++i) {
      ASSIGN_OR_RETURN(
          const std::vector<double> o,
          NumbersLine(reader, 5, "line obstacle: x1 y1 x2 y2 type"));
      VspFile::LineObstacle obstacle;
      obstacle.a = {o[0], o[1]};
      obstacle.b = {o[2], o[3]};
      ASSIGN_OR_RETURN(const int64_t type,
                       Integral(reader, o[4], "obstacle type"));
      obstacle.type = static_cast<int>(type);
      vsp.line_obstacles.push_back(obstacle);
    }
  }
  ASSIGN_OR_RETURN(const int64_t num_cylinders,
                   CountLine(reader, "the number of cylinder obstacles"));
  for (int64_t i = 0; i < num_cylinders; ++i) {
    VspFile::CylinderObstacle c;
    ASSIGN_OR_RETURN(const std::vector<double> center,
                     NumbersLine(reader, 2, "cylinder centre: x y"));
    c.center = {center[0], center[1]};
    ASSIGN_OR_RETURN(const std::vector<double> rti,
                     NumbersLine(reader, 3, "cylinder: radius type id"));
    c.radius = rti[0];
    ASSIGN_OR_RETURN(const int64_t type,
                     Integral(reader, rti[1], "cylinder type"));
    ASSIGN_OR_RETURN(const int64_t id, Integral(reader, rti[2], "cylinder id"));
    c.type = static_cast<int>(type);
    c.id = static_cast<int>(id);
    ASSIGN_OR_RETURN(const std::vector<double> se,
                     NumbersLine(reader, 2, "cylinder: start end frames"));
    ASSIGN_OR_RETURN(c.start_frame,
                     Integral(reader, se[0], "cylinder start frame"));
    ASSIGN_OR_RETURN(c.end_frame,
                     Integral(reader, se[1], "cylinder end frame"));
    vsp.cylinder_obstacles.push_back(c);
  }
  if (reader.NextNonBlank(&line)) {
    return reader.Error(
        absl::StrCat("unexpected content after the obstacles: '", line, "'"));
  }
  return vsp;
}

std::vector<Record> SampleVsp(const VspFile& vsp, int frame_step,
                              double origin_col, double origin_row) {
  std::vector<Record> records;
  for (size_t s = 0; s < vsp.splines.size(); ++s) {
    const auto& spline = vsp.splines[s];
    const int64_t first = spline.front().frame;
    const int64_t last = spline.back().frame;
    // Smallest multiple of frame_step >= first (frames may be negative).
    int64_t f = first >= 0 ? (first + frame_step - 1) / frame_step * frame_step
                           : -((-first) / frame_step) * frame_step;
    size_t seg = 0;
    for (; f <= last; f += frame_step) {
      while (seg + 1 < spline.size() && spline[seg + 1].frame < f) ++seg;
      const auto& a = spline[seg];
      const auto& b = spline[std::min(seg + 1, spline.size() - 1)];
      const double t = b.frame == a.frame
                           ? 0.0
                           : static_cast<double>(f - a.frame) /
                                 static_cast<double>(b.frame - a.frame);
      const double x = a.x + t * (b.x - a.x);
      const double y = a.y + t * (b.y - a.y);
      records.push_back(
          {f, static_cast<int64_t>(s + 1), {x + origin_col, origin_row - y}});
    }
  }
  return records;
}

}  // namespace dcm::trainer
