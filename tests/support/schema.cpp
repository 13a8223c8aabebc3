#include "schema.hpp"

#include "testing.hpp"

namespace binocle::testing {
namespace {

bool has_type(const json& v, const std::string& t) {
  if (t == "object") return v.is_object();
  if (t == "array") return v.is_array();
  if (t == "string") return v.is_string();
  if (t == "boolean") return v.is_boolean();
  if (t == "null") return v.is_null();
  if (t == "integer") return v.is_number_integer() || v.is_number_unsigned();
  if (t == "number") return v.is_number();
  return false;
}

void check(const json& root, const json& s, const json& v, const std::string& path, std::vector<std::string>& out) {
  if (s.contains("$ref")) {
    const std::string ref = s["$ref"];
    const std::string prefix = "#/$defs/";
    if (ref.rfind(prefix, 0) != 0 || !root["$defs"].contains(ref.substr(prefix.size()))) {
      out.push_back(path + ": unresolvable $ref " + ref);
      return;
    }
    check(root, root["$defs"][ref.substr(prefix.size())], v, path, out);
  }
  if (s.contains("type")) {
    bool ok = false;
    if (s["type"].is_array()) {
      for (const auto& t : s["type"]) ok = ok || has_type(v, t);
    } else {
      ok = has_type(v, s["type"]);
    }
    if (!ok) {
      out.push_back(path + ": expected type " + s["type"].dump() + ", got " + v.type_name());
      return;
    }
  }
  if (s.contains("enum")) {
    bool ok = false;
    for (const auto& e : s["enum"]) ok = ok || e == v;
    if (!ok) out.push_back(path + ": " + v.dump() + " not in " + s["enum"].dump());
  }
  if (s.contains("const") && s["const"] != v) out.push_back(path + ": expected " + s["const"].dump());
  if (v.is_number()) {
    if (s.contains("minimum") && v.get<double>() < s["minimum"].get<double>()) out.push_back(path + ": below minimum");
    if (s.contains("maximum") && v.get<double>() > s["maximum"].get<double>()) out.push_back(path + ": above maximum");
  }
  if (v.is_object()) {
    if (s.contains("required"))
      for (const auto& k : s["required"])
        if (!v.contains(k.get<std::string>())) out.push_back(path + ": missing required '" + k.get<std::string>() + "'");
    const json props = s.value("properties", json::object());
    for (auto it = v.begin(); it != v.end(); ++it) {
      if (props.contains(it.key())) check(root, props[it.key()], it.value(), path + "." + it.key(), out);
      else if (s.contains("additionalProperties") && s["additionalProperties"] == false)
        out.push_back(path + ": unexpected property '" + it.key() + "'");
    }
  }
  if (v.is_array()) {
    if (s.contains("minItems") && v.size() < s["minItems"].get<size_t>()) out.push_back(path + ": too few items");
    if (s.contains("maxItems") && v.size() > s["maxItems"].get<size_t>()) out.push_back(path + ": too many items");
    size_t first = 0;
    if (s.contains("prefixItems")) {
      for (size_t i = 0; i < s["prefixItems"].size() && i < v.size(); ++i)
        check(root, s["prefixItems"][i], v[i], path + "[" + std::to_string(i) + "]", out);
      first = s["prefixItems"].size();
    }
    if (s.contains("items"))
      for (size_t i = first; i < v.size(); ++i) check(root, s["items"], v[i], path + "[" + std::to_string(i) + "]", out);
  }
}

}  // namespace

std::vector<std::string> schema_problems(const json& schema, const json& value) {
  std::vector<std::string> out;
  check(schema, schema, value, "$", out);
  return out;
}

json load_schema(const std::string& name) { return read_json(source_dir() / "data" / "schemas" / (name + ".json")); }

}  // namespace binocle::testing
