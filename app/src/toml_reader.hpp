#pragma once
// Typed reads out of toml++ tables for the configuration files (camera,
// anomaly detection, ...): the first problem found is kept as the error with
// its file position ("<file>:<line>:<column>: <what>"), unknown keys are
// errors, and later reads become no-ops. Internal to app/.
#include <charconv>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include <toml++/toml.h>

#include "vigil/dsp/expected.hpp"

namespace vigil::app::detail {

inline std::string location(std::string_view source, const toml::source_region& region);

// The whole text of a configuration file ("<path>: cannot open <what>" or
// "... cannot read <what>").
inline Expected<std::string> readConfigText(const std::filesystem::path& path, std::string_view what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return makeError(path.string() + ": cannot open " + std::string(what));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) return makeError(path.string() + ": cannot read " + std::string(what));
  return text.str();
}

// Parses TOML text; the error is "<source>:<line>:<column>: <what>".
inline Expected<toml::table> parseToml(std::string_view text, std::string_view source_name) {
  try {
    return toml::parse(text, source_name);
  } catch (const toml::parse_error& e) {
    std::string message = location(source_name, e.source()) + ": " + std::string(e.description());
    for (char& c : message)
      if (static_cast<unsigned char>(c) < 0x20) c = ' ';  // one line, whatever the file held
    return makeError(message);
  }
}

// Shortest text that reads back as the same double, always with a '.' or an
// exponent so that TOML sees a float.
inline std::string formatDouble(double v) {
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, v);
  std::string s(buf, res.ptr);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";  // 'n': inf/nan never pass validation
  return s;
}

inline std::string location(std::string_view source, const toml::source_region& region) {
  std::string out(source);
  if (region.begin.line > 0) {
    out += ":" + std::to_string(region.begin.line);
    if (region.begin.column > 0) out += ":" + std::to_string(region.begin.column);
  }
  return out;
}

// Reads typed values out of toml tables; the first problem found is kept as
// the error, with its file position, and later reads become no-ops.
class Reader {
 public:
  explicit Reader(std::string_view source) : source_(source) {}

  bool failed() const { return error_.has_value(); }
  Error error() const { return *error_; }

  void fail(const toml::source_region& region, const std::string& message) {
    if (!error_) error_ = makeError(oneLine(location(source_, region) + ": " + message));
  }

  // An error is one line, whatever the file held (a value quoted back in a
  // message may contain escaped newlines or control characters).
  static std::string oneLine(std::string text) {
    for (char& c : text)
      if (static_cast<unsigned char>(c) < 0x20) c = ' ';
    return text;
  }

  // Unknown keys are errors: a misspelt key would otherwise silently fall back
  // to a default.
  void checkKeys(const toml::table& table, std::string_view path,
                 std::initializer_list<std::string_view> allowed) {
    for (const auto& [key, node] : table) {
      bool known = false;
      for (std::string_view a : allowed) known = known || key.str() == a;
      if (!known) fail(key.source(), "unknown key '" + qualified(path, key.str()) + "'");
    }
  }

  const toml::table* table(const toml::table& parent, std::string_view path, std::string_view key,
                           bool required) {
    const toml::node* node = parent.get(key);
    if (node == nullptr) {
      if (required) fail(parent.source(), "missing required table [" + qualified(path, key) + "]");
      return nullptr;
    }
    if (!node->is_table()) {
      fail(node->source(), "'" + qualified(path, key) + "' must be a table");
      return nullptr;
    }
    return node->as_table();
  }

  // A finite number (integers accepted). No fallback: the key is required.
  double number(const toml::table& t, std::string_view path, std::string_view key,
                std::optional<double> fallback = std::nullopt) {
    const toml::node* node = present(t, path, key, fallback.has_value());
    if (node == nullptr) return fallback.value_or(0.0);
    std::optional<double> v;
    if (node->is_floating_point()) v = node->as_floating_point()->get();
    if (node->is_integer()) v = static_cast<double>(node->as_integer()->get());
    if (!v) {
      fail(node->source(), "'" + qualified(path, key) + "' must be a number");
      return 0.0;
    }
    if (!std::isfinite(*v)) {
      fail(node->source(), "'" + qualified(path, key) + "' must be finite");
      return 0.0;
    }
    return *v;
  }

  int integer(const toml::table& t, std::string_view path, std::string_view key, int min_value,
              std::optional<int> fallback = std::nullopt) {
    const toml::node* node = present(t, path, key, fallback.has_value());
    if (node == nullptr) return fallback.value_or(0);
    if (!node->is_integer()) {
      fail(node->source(), "'" + qualified(path, key) + "' must be an integer");
      return 0;
    }
    const std::int64_t v = node->as_integer()->get();
    if (v < min_value || v > std::numeric_limits<int>::max()) {
      fail(node->source(), "'" + qualified(path, key) + "' must be an integer >= " +
                               std::to_string(min_value) + " (got " + std::to_string(v) + ")");
      return 0;
    }
    return static_cast<int>(v);
  }

  bool boolean(const toml::table& t, std::string_view path, std::string_view key,
               std::optional<bool> fallback = std::nullopt) {
    const toml::node* node = present(t, path, key, fallback.has_value());
    if (node == nullptr) return fallback.value_or(false);
    if (!node->is_boolean()) {
      fail(node->source(), "'" + qualified(path, key) + "' must be true or false");
      return false;
    }
    return node->as_boolean()->get();
  }

  std::string string(const toml::table& t, std::string_view path, std::string_view key) {
    const toml::node* node = present(t, path, key, false);
    if (node == nullptr) return {};
    if (!node->is_string()) {
      fail(node->source(), "'" + qualified(path, key) + "' must be a string");
      return {};
    }
    return node->as_string()->get();
  }

  // An optional string.
  std::string string(const toml::table& t, std::string_view path, std::string_view key,
                     std::string_view fallback) {
    if (t.get(key) == nullptr) return std::string(fallback);
    return string(t, path, key);
  }

  // An optional string that must be one of `allowed`.
  std::string choice(const toml::table& t, std::string_view path, std::string_view key,
                     std::string_view fallback, std::initializer_list<std::string_view> allowed) {
    std::string v = string(t, path, key, fallback);
    for (std::string_view a : allowed)
      if (v == a) return v;
    std::string list;
    for (std::string_view a : allowed) list += (list.empty() ? "" : " | ") + std::string(a);
    fail(regionOf(t, key), "'" + qualified(path, key) + "' must be " + list + " (got '" + v + "')");
    return std::string(fallback);
  }

  // An optional number within [min_value, max_value].
  double numberIn(const toml::table& t, std::string_view path, std::string_view key, double fallback,
                  double min_value, double max_value) {
    const double v = number(t, path, key, fallback);
    if (!failed() && !(v >= min_value && v <= max_value)) {
      std::ostringstream msg;
      msg << "'" << qualified(path, key) << "' must be within " << min_value << " and " << max_value
          << " (got " << v << ")";
      fail(regionOf(t, key), msg.str());
    }
    return v;
  }

  std::vector<double> numbers(const toml::table& t, std::string_view path, std::string_view key) {
    const toml::node* node = t.get(key);
    if (node == nullptr) return {};
    const toml::array* arr = node->as_array();
    if (arr == nullptr) {
      fail(node->source(), "'" + qualified(path, key) + "' must be an array of numbers");
      return {};
    }
    std::vector<double> out;
    for (const toml::node& item : *arr) {
      if (item.is_floating_point() && std::isfinite(item.as_floating_point()->get())) {
        out.push_back(item.as_floating_point()->get());
      } else if (item.is_integer()) {
        out.push_back(static_cast<double>(item.as_integer()->get()));
      } else {
        fail(item.source(), "'" + qualified(path, key) + "' must hold finite numbers only");
        return {};
      }
    }
    return out;
  }

  const toml::source_region& regionOf(const toml::table& t, std::string_view key) const {
    const toml::node* node = t.get(key);
    return node != nullptr ? node->source() : t.source();
  }

 private:
  static std::string qualified(std::string_view path, std::string_view key) {
    return path.empty() ? std::string(key) : std::string(path) + "." + std::string(key);
  }

  const toml::node* present(const toml::table& t, std::string_view path, std::string_view key,
                            bool optional) {
    const toml::node* node = t.get(key);
    if (node == nullptr && !optional) {
      const std::string table_name =
          path.empty() ? std::string("the top level") : "[" + std::string(path) + "]";
      fail(t.source(), table_name + " is missing required key '" + std::string(key) + "'");
    }
    return node;
  }

  std::string_view source_;
  std::optional<Error> error_;
};

}  // namespace vigil::app::detail
