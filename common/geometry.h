// Plain 2-D point types shared by every library.
#ifndef DCM_COMMON_GEOMETRY_H_
#define DCM_COMMON_GEOMETRY_H_

#include <cmath>

namespace dcm {

// A 2-D point. In image space x is the column and y is the row (pixels, y
// down); in world space x and y are metres in the dataset's ground frame.
struct Point2 {
  double x = 0.0;
  double y = 0.0;

  friend Point2 operator+(Point2 a, Point2 b) { return {a.x + b.x, a.y + b.y}; }
  friend Point2 operator-(Point2 a, Point2 b) { return {a.x - b.x, a.y - b.y}; }
  friend Point2 operator*(double s, Point2 a) { return {s * a.x, s * a.y}; }
  friend bool operator==(Point2 a, Point2 b) {
    return a.x == b.x && a.y == b.y;
  }
  friend bool operator!=(Point2 a, Point2 b) { return !(a == b); }
};

// Returns the Euclidean distance between `a` and `b`.
inline double Distance(Point2 a, Point2 b) {
  return std::hypot(a.x - b.x, a.y - b.y);
}

// Returns true if both coordinates are finite.
inline bool IsFinite(Point2 p) {
  return std::isfinite(p.x) && std::isfinite(p.y);
}

}  // namespace dcm

#endif  // DCM_COMMON_GEOMETRY_H_
