// Dim laser stripes found by their direction: a ridge's strength integrated along the ridge.
//
// A stripe only a few sigmas of the noise over its background per pixel is lost by any per-pixel
// threshold, but it is a line: averaged over a length L along its own direction its contrast stays
// while the noise falls by about sqrt(L). At each pixel of the smoothed response that is a ridge
// centre (Steger 1998: the second derivative across is negative and the first derivative's zero
// lies within half a pixel), the direction comes from the Hessian; the ridge strength is the
// smoothed response along that direction over L pixels less its mean at +-side_px across. The
// threshold is z robust sigmas of that same statistic over all ridge-centre pixels of the image
// (nearly all of them noise: a false-alarm rate, set from the image, not from a scene).
#pragma once

#include <opencv2/core.hpp>

namespace binocle {

struct RidgeSupportOptions {
  double sigma_px = 1.5;   // Gaussian smoothing of the response before the Hessian, px
  int half_length_px = 7;  // the strength is integrated over 2 * half_length_px + 1 samples along the ridge
  double side_px = 4.0;    // background: the response this far either side across the ridge, px
  double z = 6.0;          // threshold: median + z * MAD sigma of the strength over the image's ridge centres
};

struct RidgeSupport {
  cv::Mat mask;             // CV_8U, 255 where a ridge of sufficient integrated strength passes (its core
                            // pixels across the ridge, down to half its centre's smoothed contrast)
  double noise_sigma = 0;   // MAD sigma of the strength over the ridge centres, grey levels
  double threshold = 0;     // strength a ridge centre needed, grey levels
  int centres = 0;          // ridge-centre pixels evaluated
};

// `response` is CV_8U (the laser light alone: a laser-on minus laser-off difference).
RidgeSupport ridge_support(const cv::Mat& response, const RidgeSupportOptions& o);

}  // namespace binocle
