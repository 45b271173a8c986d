// World files (config/worlds/*.toml), read with toml++.
#include "vigil/drivers/sim/world.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <map>
#include <numbers>
#include <optional>
#include <string_view>

#include <toml++/toml.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace vigil::drivers::sim {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;
// Obstacles starting above this height pass over the robot's body.
constexpr double kRobotBodyHeightM = 1.0;

std::string indexed(std::string_view base, std::size_t i) {
  return std::string(base) + "[" + std::to_string(i) + "]";
}
std::string dotted(std::string_view path, std::string_view key) {
  return path.empty() ? std::string(key) : std::string(path) + "." + std::string(key);
}

// Reads typed values; the first problem is kept as "<file>:<line>: <key>: <what>"
// and later reads become no-ops (the camera_config.cpp pattern).
class Reader {
 public:
  explicit Reader(std::string source) : source_(std::move(source)) {}
  bool failed() const { return error_.has_value(); }
  Error error() const { return *error_; }

  void fail(const toml::source_region& region, std::string_view key, const std::string& what) {
    if (error_) return;
    std::string msg = source_;
    if (region.begin.line > 0) msg += ":" + std::to_string(region.begin.line);
    error_ = makeError(msg + ": " + std::string(key) + ": " + what);
  }

  void checkKeys(const toml::table& table, std::string_view path,
                 std::initializer_list<std::string_view> allowed) {
    for (const auto& [key, node] : table) {
      const bool known = std::find(allowed.begin(), allowed.end(), key.str()) != allowed.end();
      if (!known) fail(key.source(), dotted(path, key.str()), "unknown key");
    }
  }

  const toml::node* get(const toml::table& t, std::string_view path, std::string_view key, bool required) {
    const toml::node* node = t.get(key);
    if (node == nullptr && required) fail(t.source(), dotted(path, key), "missing required key");
    return node;
  }

  const toml::table* table(const toml::table& t, std::string_view path, std::string_view key, bool required) {
    const toml::node* node = get(t, path, key, required);
    if (node == nullptr) return nullptr;
    if (!node->is_table()) {
      fail(node->source(), dotted(path, key), "must be a table");
      return nullptr;
    }
    return node->as_table();
  }

  std::optional<double> asNumber(const toml::node& node) {
    if (node.is_floating_point() && std::isfinite(node.as_floating_point()->get()))
      return node.as_floating_point()->get();
    if (node.is_integer()) return static_cast<double>(node.as_integer()->get());
    return std::nullopt;
  }

  // A finite number; min_exclusive bounds it from below when given.
  double number(const toml::table& t, std::string_view path, std::string_view key,
                std::optional<double> fallback, std::optional<double> min_exclusive = std::nullopt) {
    const toml::node* node = get(t, path, key, !fallback.has_value());
    if (node == nullptr) return fallback.value_or(0.0);
    const auto v = asNumber(*node);
    if (!v) {
      fail(node->source(), dotted(path, key), "must be a finite number");
      return 0.0;
    }
    if (min_exclusive && !(*v > *min_exclusive)) {
      fail(node->source(), dotted(path, key), "must be > " + std::to_string(*min_exclusive));
      return 0.0;
    }
    return *v;
  }

  std::string string(const toml::table& t, std::string_view path, std::string_view key,
                     std::optional<std::string> fallback = std::nullopt) {
    const toml::node* node = get(t, path, key, !fallback.has_value());
    if (node == nullptr) return fallback.value_or("");
    if (!node->is_string()) {
      fail(node->source(), dotted(path, key), "must be a string");
      return {};
    }
    return node->as_string()->get();
  }

  // [a, b] as a pair of numbers.
  std::optional<std::pair<double, double>> pair(const toml::node& node, const std::string& key) {
    const toml::array* arr = node.as_array();
    if (arr == nullptr || arr->size() != 2) {
      fail(node.source(), key, "must be [x, y] (two numbers)");
      return std::nullopt;
    }
    const auto a = asNumber(*arr->get(0));
    const auto b = asNumber(*arr->get(1));
    if (!a || !b) {
      fail(node.source(), key, "must be [x, y] (two finite numbers)");
      return std::nullopt;
    }
    return std::pair{*a, *b};
  }

  std::optional<std::pair<double, double>> pair(const toml::table& t, std::string_view path,
                                                std::string_view key, bool required) {
    const toml::node* node = get(t, path, key, required);
    if (node == nullptr) return std::nullopt;
    return pair(*node, dotted(path, key));
  }

  Point2 point(const toml::table& t, std::string_view path, std::string_view key) {
    const auto p = pair(t, path, key, true);
    return p ? Point2{p->first, p->second} : Point2{};
  }

  // An array of [x, y]; the nodes are returned for line numbers.
  std::vector<Point2> points(const toml::table& t, std::string_view path, std::string_view key,
                             std::size_t min_count, std::vector<const toml::node*>* nodes = nullptr) {
    const toml::node* node = get(t, path, key, true);
    if (node == nullptr) return {};
    const toml::array* arr = node->as_array();
    if (arr == nullptr || arr->size() < min_count) {
      fail(node->source(), dotted(path, key),
           "must be an array of at least " + std::to_string(min_count) + " [x, y]");
      return {};
    }
    std::vector<Point2> out;
    for (std::size_t i = 0; i < arr->size(); ++i) {
      const auto p = pair(*arr->get(i), indexed(dotted(path, key), i));
      if (!p) return {};
      out.push_back({p->first, p->second});
      if (nodes != nullptr) nodes->push_back(arr->get(i));
    }
    return out;
  }

  const toml::source_region& regionOf(const toml::table& t, std::string_view key) const {
    const toml::node* node = t.get(key);
    return node != nullptr ? node->source() : t.source();
  }

 private:
  std::string source_;
  std::optional<Error> error_;
};

// Loads each texture once from <world folder>/textures/<name>.png and
// resamples it to power-of-two sides, so the renderer wraps with a mask.
class TextureLoader {
 public:
  TextureLoader(std::filesystem::path folder, World& world, Reader& reader)
      : folder_(std::move(folder)), world_(world), reader_(reader) {}

  int load(const toml::table& t, std::string_view path, std::string_view key, double width_m) {
    const std::string name = reader_.string(t, path, key);
    if (reader_.failed()) return -1;
    if (auto it = indices_.find(name); it != indices_.end()) return it->second;
    const std::filesystem::path file = folder_ / "textures" / (name + ".png");
    const bool plain =
        !name.empty() && name.find('/') == std::string::npos && name.find("..") == std::string::npos;
    cv::Mat image = plain ? cv::imread(file.string(), cv::IMREAD_COLOR) : cv::Mat();
    if (image.empty()) {
      reader_.fail(reader_.regionOf(t, key), dotted(path, key),
                   "cannot read texture \"" + name + "\" (" + file.string() + ")");
      return -1;
    }
    Texture tex;
    tex.name = name;
    tex.width_m = width_m;
    tex.height_m = width_m * image.rows / image.cols;
    const int w = static_cast<int>(std::bit_ceil(static_cast<unsigned>(image.cols)));
    const int h = static_cast<int>(std::bit_ceil(static_cast<unsigned>(image.rows)));
    cv::resize(image, tex.image, {w, h}, 0, 0, cv::INTER_CUBIC);
    world_.textures.push_back(std::move(tex));
    const int index = static_cast<int>(world_.textures.size()) - 1;
    indices_[name] = index;
    return index;
  }

  // A surface's texture: "texture" and "scale_m" (metres the image's width covers).
  int surface(const toml::table& t, std::string_view path) {
    const double scale = reader_.number(t, path, "scale_m", 1.0, 0.0);
    return load(t, path, "texture", scale);
  }

 private:
  std::filesystem::path folder_;
  World& world_;
  Reader& reader_;
  std::map<std::string, int> indices_;
};

void readZ(Reader& r, const toml::table& t, const std::string& path, double ceiling, Shape& s) {
  const auto z = r.pair(t, path, "z", false);
  s.z_min_m = z ? z->first : 0.0;
  s.z_max_m = z ? z->second : ceiling;
  if (z && !(s.z_min_m >= 0.0 && s.z_max_m > s.z_min_m))
    r.fail(r.regionOf(t, "z"), dotted(path, "z"), "must be [z_min, z_max] with 0 <= z_min < z_max");
}

double cross(Point2 a, Point2 b) {
  return a.x_m * b.y_m - a.y_m * b.x_m;
}
Point2 sub(Point2 a, Point2 b) {
  return {a.x_m - b.x_m, a.y_m - b.y_m};
}
double dot(Point2 a, Point2 b) {
  return a.x_m * b.x_m + a.y_m * b.y_m;
}
double norm(Point2 a) {
  return std::hypot(a.x_m, a.y_m);
}

double pointSegment(Point2 p, Point2 a, Point2 b) {
  const Point2 ab = sub(b, a);
  const double len2 = dot(ab, ab);
  const double s = len2 > 0 ? std::clamp(dot(sub(p, a), ab) / len2, 0.0, 1.0) : 0.0;
  return norm(sub(p, {a.x_m + s * ab.x_m, a.y_m + s * ab.y_m}));
}

double segmentSegment(Point2 a, Point2 b, Point2 c, Point2 d) {
  const double d1 = cross(sub(b, a), sub(c, a));
  const double d2 = cross(sub(b, a), sub(d, a));
  const double d3 = cross(sub(d, c), sub(a, c));
  const double d4 = cross(sub(d, c), sub(b, c));
  if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0))) return 0.0;
  return std::min(
      {pointSegment(a, c, d), pointSegment(b, c, d), pointSegment(c, a, b), pointSegment(d, a, b)});
}

}  // namespace

double footprintDistance(const Shape& s, Point2 a, Point2 b) {
  switch (s.kind) {
    case ShapeKind::kPlane:
      return segmentSegment(a, b, s.from, s.to);
    case ShapeKind::kCylinder:
      return std::max(0.0, pointSegment(s.centre, a, b) - s.radius_m);
    case ShapeKind::kBox: {
      const double c = std::cos(s.yaw_rad);
      const double sn = std::sin(s.yaw_rad);
      auto local = [&](Point2 p) {
        const Point2 d = sub(p, s.centre);
        return Point2{c * d.x_m + sn * d.y_m, -sn * d.x_m + c * d.y_m};
      };
      const Point2 la = local(a);
      const Point2 lb = local(b);
      const double hx = 0.5 * s.size_x_m;
      const double hy = 0.5 * s.size_y_m;
      auto inside = [&](Point2 p) { return std::abs(p.x_m) <= hx && std::abs(p.y_m) <= hy; };
      if (inside(la) || inside(lb)) return 0.0;
      const Point2 k[4] = {{-hx, -hy}, {hx, -hy}, {hx, hy}, {-hx, hy}};
      double best = segmentSegment(la, lb, k[3], k[0]);
      for (int i = 0; i < 3; ++i) best = std::min(best, segmentSegment(la, lb, k[i], k[i + 1]));
      return best;
    }
  }
  return 0.0;
}

std::vector<Point2> routePath(const World& world, double step_m, std::vector<int>* source_index) {
  const auto& w = world.route_waypoints;
  std::vector<Point2> out;
  if (source_index != nullptr) source_index->clear();
  if (w.empty()) return out;
  auto emit = [&](Point2 p, int src) {
    out.push_back(p);
    if (source_index != nullptr) source_index->push_back(src);
  };
  auto line = [&](Point2 a, Point2 b, int src) {
    const double len = norm(sub(b, a));
    const int n = std::max(1, static_cast<int>(std::ceil(len / step_m)));
    for (int k = 1; k <= n; ++k) {
      const double f = static_cast<double>(k) / n;
      emit({a.x_m + f * (b.x_m - a.x_m), a.y_m + f * (b.y_m - a.y_m)}, src);
    }
  };
  emit(w[0], 0);
  Point2 cursor = w[0];
  const std::size_t n = w.size();
  for (std::size_t i = 1; i < n; ++i) {
    const int src = static_cast<int>(i - 1);
    if (i + 1 == n) {
      line(cursor, w[i], src);
      break;
    }
    const Point2 din_v = sub(w[i], w[i - 1]);
    const Point2 dout_v = sub(w[i + 1], w[i]);
    const double len_in = norm(din_v);
    const double len_out = norm(dout_v);
    if (len_in < 1e-9 || len_out < 1e-9) {
      line(cursor, w[i], src);
      cursor = w[i];
      continue;
    }
    const Point2 din{din_v.x_m / len_in, din_v.y_m / len_in};
    const Point2 dout{dout_v.x_m / len_out, dout_v.y_m / len_out};
    const double turn = std::atan2(cross(din, dout), dot(din, dout));  // + = left
    if (std::abs(turn) < 1e-6) {
      line(cursor, w[i], src);
      cursor = w[i];
      continue;
    }
    const double half_tan = std::tan(0.5 * std::abs(turn));
    // The previous arc used up part of the incoming segment.
    const double avail_in = norm(sub(w[i], cursor));
    const double tangent = std::min({world.route_corner_radius_m * half_tan, avail_in, 0.5 * len_out});
    const double radius = tangent / half_tan;
    const Point2 start{w[i].x_m - din.x_m * tangent, w[i].y_m - din.y_m * tangent};
    line(cursor, start, src);
    const double side = turn > 0 ? 1.0 : -1.0;
    const Point2 centre{start.x_m - side * din.y_m * radius, start.y_m + side * din.x_m * radius};
    const double a0 = std::atan2(start.y_m - centre.y_m, start.x_m - centre.x_m);
    const int steps = std::max(2, static_cast<int>(std::ceil(std::abs(turn) * radius / step_m)));
    for (int k = 1; k <= steps; ++k) {
      const double a = a0 + turn * k / steps;
      emit({centre.x_m + radius * std::cos(a), centre.y_m + radius * std::sin(a)}, static_cast<int>(i));
    }
    cursor = out.back();
  }
  return out;
}

double pathLength(const std::vector<Point2>& path) {
  double len = 0.0;
  for (std::size_t i = 1; i < path.size(); ++i) len += norm(sub(path[i], path[i - 1]));
  return len;
}

Point2 personPosition(const Person& person, double t_s) {
  if (person.path.empty()) return {};
  const double total = pathLength(person.path);
  if (total <= 0.0) return person.path.front();
  double s = std::fmod(std::max(0.0, t_s - person.start_s) * person.speed_mps, 2.0 * total);
  if (s > total) s = 2.0 * total - s;  // walking back
  for (std::size_t i = 1; i < person.path.size(); ++i) {
    const Point2 d = sub(person.path[i], person.path[i - 1]);
    const double len = norm(d);
    if (s <= len || i + 1 == person.path.size()) {
      const double f = len > 0 ? std::min(1.0, s / len) : 0.0;
      return {person.path[i - 1].x_m + f * d.x_m, person.path[i - 1].y_m + f * d.y_m};
    }
    s -= len;
  }
  return person.path.back();
}

Expected<World> loadWorld(const std::filesystem::path& toml_file) {
  const std::string source = toml_file.string();
  toml::table root;
  try {
    root = toml::parse_file(source);
  } catch (const toml::parse_error& e) {
    std::string msg = source;
    if (e.source().begin.line > 0) msg += ":" + std::to_string(e.source().begin.line);
    return makeError(msg + ": " + std::string(e.description()));
  }
  World world;
  world.source = toml_file;
  Reader r(source);
  TextureLoader textures(toml_file.parent_path(), world, r);
  r.checkKeys(root, "", {"world", "plane", "box", "cylinder", "route", "anomalies"});

  if (const toml::table* t = r.table(root, "", "world", true)) {
    r.checkKeys(*t, "world", {"name", "ceiling_height_m", "floor", "ceiling"});
    world.name = r.string(*t, "world", "name");
    world.ceiling_height_m = r.number(*t, "world", "ceiling_height_m", std::nullopt, kCameraHeightM);
    for (std::string_view key : {"floor", "ceiling"}) {
      if (const toml::table* s = r.table(*t, "world", key, true)) {
        const std::string path = dotted("world", key);
        r.checkKeys(*s, path, {"texture", "scale_m"});
        (key == "floor" ? world.floor_texture : world.ceiling_texture) = textures.surface(*s, path);
      }
    }
  }
  const double ceiling = world.ceiling_height_m;

  // [[plane]], [[box]], [[cylinder]]: arrays of tables.
  for (std::string_view kind : {"plane", "box", "cylinder"}) {
    const toml::node* node = root.get(kind);
    if (node == nullptr) continue;
    const toml::array* arr = node->as_array();
    if (arr == nullptr || !arr->is_array_of_tables()) {
      r.fail(node->source(), kind, "must be an array of tables [[" + std::string(kind) + "]]");
      continue;
    }
    for (std::size_t i = 0; i < arr->size(); ++i) {
      const toml::table& t = *arr->get(i)->as_table();
      const std::string path = indexed(kind, i);
      Shape s;
      s.line = static_cast<int>(t.source().begin.line);
      s.name = r.string(t, path, "name");
      if (kind == "plane") {
        r.checkKeys(t, path, {"name", "from", "to", "z", "texture", "scale_m"});
        s.kind = ShapeKind::kPlane;
        s.from = r.point(t, path, "from");
        s.to = r.point(t, path, "to");
        if (!r.failed() && norm(sub(s.to, s.from)) < 1e-6)
          r.fail(r.regionOf(t, "to"), dotted(path, "to"), "equals 'from'");
      } else if (kind == "box") {
        r.checkKeys(t, path, {"name", "centre", "size", "yaw_deg", "z", "texture", "scale_m"});
        s.kind = ShapeKind::kBox;
        s.centre = r.point(t, path, "centre");
        const auto size = r.pair(t, path, "size", true);
        if (size && !(size->first > 0 && size->second > 0))
          r.fail(r.regionOf(t, "size"), dotted(path, "size"), "must be positive");
        if (size) {
          s.size_x_m = size->first;
          s.size_y_m = size->second;
        }
        s.yaw_rad = r.number(t, path, "yaw_deg", 0.0) * kDegToRad;
      } else {
        r.checkKeys(t, path, {"name", "centre", "radius_m", "z", "texture", "scale_m"});
        s.kind = ShapeKind::kCylinder;
        s.centre = r.point(t, path, "centre");
        s.radius_m = r.number(t, path, "radius_m", std::nullopt, 0.0);
      }
      readZ(r, t, path, ceiling, s);
      s.texture = textures.surface(t, path);
      world.shapes.push_back(std::move(s));
    }
  }

  std::vector<const toml::node*> waypoint_nodes;
  if (const toml::table* t = r.table(root, "", "route", true)) {
    r.checkKeys(*t, "route", {"waypoints", "corner_radius_m"});
    world.route_waypoints = r.points(*t, "route", "waypoints", 2, &waypoint_nodes);
    world.route_corner_radius_m = r.number(*t, "route", "corner_radius_m", 0.6, 0.0);
  }

  if (const toml::table* a = r.table(root, "", "anomalies", true)) {
    r.checkKeys(*a, "anomalies", {"suitcase", "person", "lamp"});
    if (const toml::table* t = r.table(*a, "anomalies", "suitcase", true)) {
      const std::string path = "anomalies.suitcase";
      r.checkKeys(*t, path, {"centre", "size", "yaw_deg", "height_m", "texture", "scale_m"});
      world.suitcase.centre = r.point(*t, path, "centre");
      if (const auto size = r.pair(*t, path, "size", false)) {
        if (!(size->first > 0 && size->second > 0))
          r.fail(r.regionOf(*t, "size"), dotted(path, "size"), "must be positive");
        world.suitcase.size_x_m = size->first;
        world.suitcase.size_y_m = size->second;
      }
      world.suitcase.yaw_rad = r.number(*t, path, "yaw_deg", 0.0) * kDegToRad;
      world.suitcase.height_m = r.number(*t, path, "height_m", 0.65, 0.0);
      world.suitcase.texture = textures.surface(*t, path);
    }
    if (const toml::table* t = r.table(*a, "anomalies", "person", true)) {
      const std::string path = "anomalies.person";
      r.checkKeys(*t, path, {"path", "speed_mps", "start_s", "radius_m", "height_m", "texture", "scale_m"});
      world.person.path = r.points(*t, path, "path", 1);
      world.person.speed_mps = r.number(*t, path, "speed_mps", 1.2, 0.0);
      world.person.start_s = r.number(*t, path, "start_s", 0.0);
      world.person.radius_m = r.number(*t, path, "radius_m", 0.225, 0.0);
      world.person.height_m = r.number(*t, path, "height_m", 1.70, 0.0);
      world.person.texture = textures.surface(*t, path);
    }
    if (const toml::table* t = r.table(*a, "anomalies", "lamp", true)) {
      const std::string path = "anomalies.lamp";
      r.checkKeys(*t, path, {"min", "max", "off_gain", "edge_m"});
      world.lamp.min = r.point(*t, path, "min");
      world.lamp.max = r.point(*t, path, "max");
      if (!r.failed() &&
          !(world.lamp.max.x_m > world.lamp.min.x_m && world.lamp.max.y_m > world.lamp.min.y_m))
        r.fail(r.regionOf(*t, "max"), dotted(path, "max"), "must exceed 'min' in x and y");
      world.lamp.off_gain = r.number(*t, path, "off_gain", 0.35, 0.0);
      if (!r.failed() && world.lamp.off_gain > 1.0)
        r.fail(r.regionOf(*t, "off_gain"), dotted(path, "off_gain"), "must be in (0, 1]");
      world.lamp.edge_m = r.number(*t, path, "edge_m", 0.3, 0.0);
    }
  }
  if (r.failed()) return r.error();

  // The route must keep the robot's radius from everything it could hit.
  std::vector<int> src;
  const std::vector<Point2> path = routePath(world, 0.05, &src);
  for (std::size_t k = 1; k < path.size(); ++k) {
    for (const Shape& s : world.shapes) {
      if (s.z_min_m >= kRobotBodyHeightM) continue;
      const double d = footprintDistance(s, path[k - 1], path[k]);
      if (d < kRobotRadiusM) {
        const auto wi = static_cast<std::size_t>(src[k]);
        char what[96];
        std::snprintf(what, sizeof what, " (clearance %.2f m < %.2f m)", d, kRobotRadiusM);
        r.fail(waypoint_nodes[wi]->source(), indexed("route.waypoints", wi),
               "passes through \"" + s.name + "\"" + what);
        return r.error();
      }
    }
  }
  return world;
}

}  // namespace vigil::drivers::sim
