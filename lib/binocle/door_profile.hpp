// A door from one laser line's profile (issue #22): the line across a wall with a door frame lies
// on the wall's line (floor frame: lateral, forward) except where it passes through the opening
// (far behind, or not returned) and on the jambs' inner faces (just behind the front, at the
// corners). Works on a single stripe of a single frame, any door yaw within `profile_max_yaw_deg`.
// Every figure comes with a ±1σ propagated from the stripe's own noise (the residuals of its
// points about the fitted wall line), or is NaN with a reason.
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "binocle/laser_measure.hpp"
#include "binocle/stats.hpp"

namespace binocle::laser {

// One stripe point in the floor frame, mm: lateral (+ right), forward, height above the floor.
struct ProfilePoint {
  double lat = 0, fw = 0, height = 0;
};

using binocle::robust_sigma;  // stats.hpp

// The door an ordered stripe shows (points in viewing-angle order, as along the image line), or
// nullopt; `why` says what was missing when none. Uses Options' door_min/max_width_mm, clear_mm,
// jamb_max_width_mm and the profile_* fields.
std::optional<Door> door_from_profile(const std::vector<ProfilePoint>& stripe, const Options& options,
                                      std::string* why = nullptr);

}  // namespace binocle::laser
