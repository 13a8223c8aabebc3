// Checked conversions of the fields tools read from JSON records: a value that cannot be what the
// record means is bad input naming the record and the field, never undefined behaviour.
#pragma once
#include <cmath>
#include <string>

#include "binocle/io.hpp"

namespace binocle {

// A JSON number a record uses as an int (an id, a width), truncated toward zero: a non-number or a
// value outside int's range is bad_input "<where>: <field> must be a number in int's range".
int json_int(const json& value, const std::string& where, const std::string& field);

// The largest |coordinate| a record's 3D point may have, mm (1000 km: no sensor of ours measures
// that far; beyond it the stages' bins and casts would overflow). NaN and inf fail too.
constexpr double kMaxCoordinateMm = 1e9;
inline bool plausible_mm(double v) { return std::abs(v) <= kMaxCoordinateMm; }

}  // namespace binocle
