// Small robust statistics shared by the estimators.
#pragma once
#include <vector>

namespace binocle {

// The median of v: for an even count the mean of the two middle values; `if_empty` when v is empty.
double median(std::vector<double> v, double if_empty);

// The element of rank size/2 (the upper middle one for an even count): always a value of v, as
// robust line fits and thresholds want; NaN when v is empty.
double upper_median(std::vector<double> v);

// The median of 25 finite values (the 13th smallest) by a fixed min/max network: no branches,
// ~4x faster than counting ranks (a 5x5 neighbourhood's median in obstacles).
float median_of_25(const float* v);  // v[0] .. v[24]

}  // namespace binocle
