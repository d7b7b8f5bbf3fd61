// Rasterisation of the synthetic scene: reference image and masks (internal
// to dcm::synth).
#ifndef DCM_SYNTH_RENDER_H_
#define DCM_SYNTH_RENDER_H_

#include <cstdint>
#include <opencv2/core.hpp>

#include "synth/layout.h"

namespace dcm::synth {

// Returns a CV_8UC1 image of Surface values: pixel (col, row) holds
// layout.SurfaceAt({col / pixels_per_metre, row / pixels_per_metre}).
cv::Mat RasterizeSurfaces(const Layout& layout, int width, int height,
                          double pixels_per_metre);

// Returns the top-down reference image (CV_8UC3, BGR) of `surfaces`, with a
// texture drawn from `texture_seed`. The slow zone gets `slow_zone_tint`
// grey levels more red than the pavement around it (0 = invisible).
cv::Mat RenderReference(const cv::Mat& surfaces, const Layout& layout,
                        double pixels_per_metre, int slow_zone_tint,
                        uint64_t texture_seed);

// Returns walkable.png: 1 where the surface is walkable, 0 elsewhere.
cv::Mat WalkableMask(const cv::Mat& surfaces);
// Returns map.png: 255 on obstacles, 0 elsewhere.
cv::Mat ObstacleMask(const cv::Mat& surfaces);

}  // namespace dcm::synth

#endif  // DCM_SYNTH_RENDER_H_
