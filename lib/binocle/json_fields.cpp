#include "binocle/json_fields.hpp"

#include <cmath>

#include "binocle/error.hpp"

namespace binocle {

int json_int(const json& value, const std::string& where, const std::string& field) {
  // -2^31 - 1 < v < 2^31: what int(v) holds after truncation (NaN fails both).
  const double v = value.is_number() ? value.get<double>() : std::nan("");
  if (!(v > -2147483649.0 && v < 2147483648.0)) throw_bad_input(where, field + " must be a number in int's range");
  return int(v);
}

}  // namespace binocle
