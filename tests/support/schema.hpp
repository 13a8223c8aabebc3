// A small JSON Schema (draft 2020-12 subset) validator for the record schemas in data/schemas/:
// type, enum, const, required, properties, additionalProperties (bool), items, prefixItems,
// minItems, maxItems, minimum, maximum, $ref to "#/$defs/<name>".
#pragma once
#include <string>
#include <vector>

#include "binocle/io.hpp"

namespace binocle::testing {

// Problems found, each "path: message"; empty = valid.
std::vector<std::string> schema_problems(const json& schema, const json& value);
// Loads data/schemas/<name>.json.
json load_schema(const std::string& name);

}  // namespace binocle::testing
