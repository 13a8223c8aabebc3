// Stripe options: names of the enums, validation, the JSON field list.
#include <string>
#include <vector>

#include "binocle/error.hpp"
#include "binocle/stripes.hpp"

namespace binocle {
namespace {

bool valid_range(const std::vector<int>& v) { return v.size() == 3; }

}  // namespace

std::string to_string(CentreMethod m) {
  switch (m) {
    case CentreMethod::centroid: return "centroid";
    case CentreMethod::gaussian: return "gaussian";
    case CentreMethod::steger: return "steger";
  }
  return "gaussian";
}

CentreMethod centre_method_from_string(const std::string& s) {
  if (s == "centroid") return CentreMethod::centroid;
  if (s == "gaussian") return CentreMethod::gaussian;
  if (s == "steger") return CentreMethod::steger;
  throw_bad_input("", "unknown centre method '" + s + "' (centroid, gaussian, steger)");
}

std::string to_string(Segmentation s) {
  switch (s) {
    case Segmentation::brightness: return "brightness";
    case Segmentation::red: return "red";
    case Segmentation::green: return "green";
    case Segmentation::difference: return "difference";
    case Segmentation::ratio: return "ratio";
    case Segmentation::chroma: return "chroma";
    case Segmentation::automatic: return "auto";
  }
  return "brightness";
}

Segmentation segmentation_from_string(const std::string& s) {
  if (s == "brightness") return Segmentation::brightness;
  if (s == "red") return Segmentation::red;
  if (s == "green") return Segmentation::green;
  if (s == "difference") return Segmentation::difference;
  if (s == "ratio") return Segmentation::ratio;
  if (s == "chroma") return Segmentation::chroma;
  if (s == "auto") return Segmentation::automatic;
  throw_bad_input("", "unknown segmentation '" + s + "' (auto, brightness, red, green, chroma, difference, ratio)");
}

std::string to_string(StripeOrientation o) {
  switch (o) {
    case StripeOrientation::horizontal: return "horizontal";
    case StripeOrientation::vertical: return "vertical";
    case StripeOrientation::both: return "both";
  }
  return "both";
}

StripeOrientation stripe_orientation_from_string(const std::string& s) {
  if (s == "horizontal") return StripeOrientation::horizontal;
  if (s == "vertical") return StripeOrientation::vertical;
  if (s == "both") return StripeOrientation::both;
  throw_bad_input("", "unknown orientation '" + s + "' (horizontal, vertical, both)");
}

bool StripeOptions::validate(std::string* why) const {
  auto fail = [&](const std::string& w) {
    if (why) *why = w;
    return false;
  };
  if (channel != "max" && channel != "gray" && channel != "red" && channel != "green" && channel != "blue")
    return fail("channel must be max, gray, red, green or blue");
  if (!valid_range(hsv_lo1) || !valid_range(hsv_hi1)) return fail("hsv_lo1/hsv_hi1 must have 3 values");
  if (!(hsv_lo2.empty() && hsv_hi2.empty()) && (!valid_range(hsv_lo2) || !valid_range(hsv_hi2)))
    return fail("hsv_lo2/hsv_hi2 must have 3 values or be empty");
  if (ratio_floor < 1 || ratio_floor > 255) return fail("ratio_floor must be in [1, 255]");
  if (median_ksize != 0 && median_ksize != 3 && median_ksize != 5) return fail("median_ksize must be 0, 3 or 5");
  if (tophat_px < 0 || tophat_px > 255) return fail("tophat_px must be in [0, 255]");
  if (threshold < 0 || threshold > 255) return fail("threshold must be in [0, 255] (0 = automatic)");
  if (min_contrast < 0 || min_contrast > 255) return fail("min_contrast must be in [0, 255]");
  if (!(noise_contrast == -1 || (noise_contrast >= 0 && noise_contrast <= 100)))
    return fail("noise_contrast must be -1 (auto) or in [0, 100] (0 = off)");
  if (ridge < 0 || ridge > 1) return fail("ridge must be 0 or 1");
  if (ridge_length_px < 3 || ridge_length_px > 101) return fail("ridge_length_px must be in [3, 101]");
  if (!(ridge_z >= 2 && ridge_z <= 50)) return fail("ridge_z must be in [2, 50]");
  if (saturation_level < 1 || saturation_level > 256) return fail("saturation_level must be in [1, 256]");
  if (!(steger_sigma_px >= 0.5 && steger_sigma_px <= 10)) return fail("steger_sigma_px must be in [0.5, 10]");
  if (max_width_px < 1 || max_width_px > 60) return fail("max_width_px must be in [1, 60]");
  if (max_gap_px < 0) return fail("max_gap_px must be >= 0");
  if (!(max_jump_px > 0)) return fail("max_jump_px must be > 0");
  if (min_points < 2) return fail("min_points must be >= 2");
  if (grid_k < 1 || grid_k > 64) return fail("grid_k must be in [1, 64]");
  if (hysteresis < -1 || hysteresis > 1) return fail("hysteresis must be -1 (auto), 0 or 1");
  if (weak_contrast < 0 || weak_contrast > 255) return fail("weak_contrast must be in [0, 255] (0 = automatic)");
  if (weak_min_points < 0) return fail("weak_min_points must be >= 0 (0 = off)");
  if (refit_narrow < -1 || refit_narrow > 1) return fail("refit_narrow must be -1 (auto), 0 or 1");
  if (!(end_edge_px >= 0 && end_edge_px <= 5)) return fail("end_edge_px must be in [0, 5] (0 = off)");
  if (chroma_box_px < 3 || chroma_box_px > 255) return fail("chroma_box_px must be in [3, 255]");
  if (!(chroma_sigma_px >= 0 && chroma_sigma_px <= 5)) return fail("chroma_sigma_px must be in [0, 5] (0 = off)");
  if (!(min_chroma > 0)) return fail("min_chroma must be > 0");
  if (structure < -1 || structure > 1) return fail("structure must be -1 (auto), 0 or 1");
  if (min_length_px < 0) return fail("min_length_px must be >= 0");
  if (!(max_width_spread > 0)) return fail("max_width_spread must be > 0");
  if (!(max_roughness_px > 0)) return fail("max_roughness_px must be > 0");
  if (!(max_peak_spread > 0)) return fail("max_peak_spread must be > 0");
  if (!(min_coverage >= 0 && min_coverage <= 1)) return fail("min_coverage must be in [0, 1]");
  return true;
}

json to_json(const StripeOptions& o) {
  return json{{"segmentation", to_string(o.segmentation)},
              {"channel", o.channel},
              {"hsv_lo1", o.hsv_lo1},
              {"hsv_hi1", o.hsv_hi1},
              {"hsv_lo2", o.hsv_lo2},
              {"hsv_hi2", o.hsv_hi2},
              {"ratio_floor", o.ratio_floor},
              {"median_ksize", o.median_ksize},
              {"clahe", o.clahe},
              {"tophat_px", o.tophat_px},
              {"threshold", o.threshold},
              {"min_contrast", o.min_contrast},
              {"noise_contrast", o.noise_contrast},
              {"hysteresis", o.hysteresis < 0 ? json("auto") : json(o.hysteresis == 1)},
              {"weak_contrast", o.weak_contrast},
              {"weak_min_points", o.weak_min_points},
              {"ridge", o.ridge},
              {"ridge_length_px", o.ridge_length_px},
              {"ridge_z", o.ridge_z},
              {"saturation_level", o.saturation_level},
              {"method", to_string(o.method)},
              {"steger_sigma_px", o.steger_sigma_px},
              {"orientation", to_string(o.orientation)},
              {"max_width_px", o.max_width_px},
              {"max_gap_px", o.max_gap_px},
              {"max_jump_px", o.max_jump_px},
              {"min_points", o.min_points},
              {"grid_k", o.grid_k},
              {"refit_narrow", o.refit_narrow},
              {"end_edge_px", o.end_edge_px},
              {"chroma_box_px", o.chroma_box_px},
              {"chroma_sigma_px", o.chroma_sigma_px},
              {"min_chroma", o.min_chroma},
              {"structure", o.structure},
              {"min_length_px", o.min_length_px},
              {"max_width_spread", o.max_width_spread},
              {"max_peak_spread", o.max_peak_spread},
              {"min_coverage", o.min_coverage},
              {"max_roughness_px", o.max_roughness_px}};
}

void from_json(const json& j, StripeOptions& o, const std::string& name) {
  if (!j.is_object()) throw_bad_input(name, "stripe options must be a JSON object");
  auto get = [&](const char* key, auto& field) {
    if (!j.contains(key)) return;
    try {
      j.at(key).get_to(field);
    } catch (const json::exception&) {
      throw_bad_input(name, std::string("bad value for '") + key + "'");
    }
  };
  std::string s;
  if (j.contains("segmentation")) {
    get("segmentation", s);
    o.segmentation = segmentation_from_string(s);
  }
  if (j.contains("method")) {
    get("method", s);
    o.method = centre_method_from_string(s);
  }
  if (j.contains("orientation")) {
    get("orientation", s);
    o.orientation = stripe_orientation_from_string(s);
  }
  get("channel", o.channel);
  get("hsv_lo1", o.hsv_lo1);
  get("hsv_hi1", o.hsv_hi1);
  get("hsv_lo2", o.hsv_lo2);
  get("hsv_hi2", o.hsv_hi2);
  get("ratio_floor", o.ratio_floor);
  get("median_ksize", o.median_ksize);
  get("clahe", o.clahe);
  get("tophat_px", o.tophat_px);
  get("threshold", o.threshold);
  get("min_contrast", o.min_contrast);
  get("noise_contrast", o.noise_contrast);
  if (j.contains("hysteresis")) {
    const json& h = j["hysteresis"];
    if (h.is_boolean())
      o.hysteresis = h.get<bool>() ? 1 : 0;
    else if (h.is_string() && h.get<std::string>() == "auto")
      o.hysteresis = -1;
    else if (h.is_number_integer())
      o.hysteresis = h.get<int>();
    else
      throw_bad_input(name, "bad value for 'hysteresis' (true, false or \"auto\")");
  }
  get("weak_contrast", o.weak_contrast);
  get("weak_min_points", o.weak_min_points);
  get("ridge", o.ridge);
  get("ridge_length_px", o.ridge_length_px);
  get("ridge_z", o.ridge_z);
  get("saturation_level", o.saturation_level);
  get("steger_sigma_px", o.steger_sigma_px);
  get("max_width_px", o.max_width_px);
  get("max_gap_px", o.max_gap_px);
  get("max_jump_px", o.max_jump_px);
  get("min_points", o.min_points);
  get("grid_k", o.grid_k);
  get("refit_narrow", o.refit_narrow);
  get("end_edge_px", o.end_edge_px);
  get("chroma_box_px", o.chroma_box_px);
  get("chroma_sigma_px", o.chroma_sigma_px);
  get("min_chroma", o.min_chroma);
  get("structure", o.structure);
  get("min_length_px", o.min_length_px);
  get("max_width_spread", o.max_width_spread);
  get("max_peak_spread", o.max_peak_spread);
  get("min_coverage", o.min_coverage);
  get("max_roughness_px", o.max_roughness_px);
}

}  // namespace binocle
