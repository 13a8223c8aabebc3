// Internal to the stripe extractor (stripes*.cpp): the helpers one concept's file hands to another.
// Not installed, not for callers.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "binocle/stripes.hpp"

namespace binocle::stripes_detail {

// stripes_response.cpp
// One channel of a BGR image by name (blue, green, red, gray, else the largest of the three).
cv::Mat pick_channel(const cv::Mat& image, const std::string& channel);
// Automatic threshold from a sparse sample: background median plus half the way to the bright
// tail (99.9th percentile), at least min_contrast above the background.
int auto_threshold(const cv::Mat& r, int min_contrast, int* background = nullptr, double* sigma = nullptr);

// stripes_ends.cpp
// Sub-pixel ends of a stripe from the response (see Stripe::end_lo): the plateau-fraction
// estimate, and the profile one where that finds light going on past the end.
void locate_ends_profile(const cv::Mat& r, Stripe& st);
// Stripe ends moved onto the laser-off image's silhouette edges (StripeOptions::end_edge_px).
void refine_ends_on_edges(const cv::Mat& off, std::vector<Stripe>& stripes, double max_shift_px);

// stripes_crossings.cpp
std::vector<StripeCrossing> find_crossings(const std::vector<Stripe>& stripes);
// Inside a crossing each stripe's profiles hold the other stripe's light too, so its centres there
// are missing or pulled towards the other stripe. They are replaced by the line through the
// stripe's own points on both sides of the crossing (the crossing itself is located the same way).
void fill_crossings(std::vector<Stripe>& stripes, const std::vector<StripeCrossing>& crossings);

}  // namespace binocle::stripes_detail
