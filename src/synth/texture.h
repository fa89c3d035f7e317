#pragma once
// Procedural textures for synthetic images with exact ground truth.
#include <cstdint>

#include <opencv2/core.hpp>

namespace hddnet {
namespace synth {

// A CV_8UC3 (BGR) "natural-looking" texture, rich in corners and blobs at many scales:
// layered value noise over several octaves, then random filled ellipses, rotated
// rectangles, polygons, lines and small dots of varied colour and contrast (largest
// first, so small structure stays visible), then a fine grain so that no region is
// perfectly flat. Nothing repeats periodically (repetition confuses matching).
// Deterministic: the same (width, height, seed) gives the same pixels on every run and
// platform (own arithmetic on std::mt19937, OpenCV's integer drawing routines).
// Throws Error when width or height is not positive.
cv::Mat MakeTexture(int width, int height, uint32_t seed);

// Layered value noise only (no shapes), CV_32FC3 roughly in [-1, 1]: `min_cell` and
// `max_cell` are the finest and coarsest lattice spacings in pixels, octaves halve the
// spacing and weigh each octave by spacing^`persistence_exponent`.
cv::Mat ValueNoise(int width, int height, uint32_t seed, double min_cell, double max_cell,
                   double persistence_exponent);

}  // namespace synth
}  // namespace hddnet
