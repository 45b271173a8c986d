#pragma once
// The route store: the file that teaching writes and patrol reads.
//
// A route is a sequence of references, each its odometry pose, its distance
// along the route and one or more panoramas (for example the grey navigation
// panorama 360x64 CV_8UC1 and the colour anomaly panorama 720x128 CV_8UC3),
// preceded by a header with the format version and the camera model TOML the
// route was taught with. The on-disk layout is documented at the top of
// app/src/route_store.cpp.
//
// Guarantees (docs/datasets.md, "Route file"):
//  * every record carries a CRC32; RouteReader::open() checks all of them
//    and refuses the whole file, naming the file and the record, rather
//    than handing out part of a route;
//  * RouteWriter streams into "<route>.tmp" beside the route and only
//    commit() (fsync, rename, fsync of the directory) replaces the route, so
//    a power cut or a kill during teaching leaves either the previous route
//    or the complete new one;
//  * neither side holds image data in proportion to the route length: the
//    writer keeps a 16-byte index entry per reference, the reader a pose
//    table and an index entry per reference (64 bytes), and images are
//    decoded one record at a time on demand (ReferenceWindowCache keeps a
//    fixed-size window of them).
//
// None of this is for the per-frame control path: it allocates, does file
// I/O and builds error strings. Loads belong to a lower-priority task that
// hands decoded references over.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vigil/dsp/expected.hpp"

namespace vigil::app {

// The only format version this firmware writes and reads. A file with a
// higher version is refused with a message that asks for newer firmware.
constexpr std::uint32_t kRouteFormatVersion = 1;

// Window capacity that fits the control task's 11 references around the
// current position plus as many again being prefetched ahead of the robot.
constexpr std::size_t kDefaultReferenceWindowCapacity = std::size_t{2} * 11;

// How each image of a reference is stored. Both are lossless.
enum class RouteImageCodec : std::uint32_t {
  kRaw = 0,  // pixel rows as they are
  kPng = 1,  // PNG, zlib level 1 (the default; see route_store.cpp for why)
};

// One image slot of every reference: all references of a route carry the
// same images with the same size and type.
struct RouteImageSpec {
  std::string name;  // e.g. "nav_grey", "anomaly_colour"; non-empty, for messages
  int width_px = 0;
  int height_px = 0;
  int cv_type = 0;  // CV_8UC1, CV_8UC3 or CV_8UC4
};

// What the writer is told about the route besides the camera model.
struct RouteHeaderInfo {
  std::vector<RouteImageSpec> images;  // at least one
  RouteImageCodec codec = RouteImageCodec::kPng;
};

// The header as read back.
struct RouteHeader {
  std::uint32_t format_version = 0;
  std::string camera_config_toml;  // the camera model the route was taught with, verbatim
  RouteHeaderInfo info;
};

// Pose of one reference (odometry frame at teach time).
struct RouteReferenceMeta {
  std::uint32_t index = 0;  // 0, 1, 2, ... in route order
  double distance_m = 0.0;  // along the route, non-decreasing
  double x_m = 0.0;
  double y_m = 0.0;
  double heading_rad = 0.0;
  std::int64_t capture_time_ns = 0;  // the frame's sample timestamp
};

// Where a reference record lies in the file (diagnostics and tests).
struct RouteRecordSpan {
  std::uint64_t offset_bytes = 0;
  std::uint64_t size_bytes = 0;
};

// Writes a route crash-safely. Move-only; one writer per route file at a time
// (a second create() on the same route fails while the first is alive).
class RouteWriter {
 public:
  // Creates "<route_file>.tmp" in the same directory and writes the header.
  // The existing route, if any, is not touched until commit().
  static Expected<RouteWriter> create(const std::filesystem::path& route_file, std::string camera_config_toml,
                                      RouteHeaderInfo info);

  // The temporary file a writer for `route_file` writes to.
  static std::filesystem::path tempPathFor(const std::filesystem::path& route_file);

  RouteWriter(RouteWriter&& other) noexcept;
  RouteWriter& operator=(RouteWriter&& other) noexcept;
  RouteWriter(const RouteWriter&) = delete;
  RouteWriter& operator=(const RouteWriter&) = delete;
  // Without a successful commit() the temporary file is removed and the
  // previous route stays as it was.
  ~RouteWriter();

  // Appends one reference; `images` must match RouteHeaderInfo::images in
  // count, size and type, and meta.index must equal count(). The record goes
  // to the file at once; memory does not grow with the number of references
  // beyond a 16-byte index entry each. After an error the writer refuses
  // further appends and commit().
  Expected<void> append(const RouteReferenceMeta& meta, std::span<const cv::Mat> images);

  // Writes index and footer, fsyncs the file, renames it over the route and
  // fsyncs the directory. Refuses a route without references (so that a
  // stray double press of the teach button cannot replace a good route with
  // an empty one).
  Expected<void> commit();

  std::size_t count() const { return index_.size(); }
  const std::filesystem::path& routePath() const { return route_path_; }

 private:
  struct IndexEntry {
    std::uint64_t offset_bytes;
    std::uint32_t size_bytes;
    std::uint32_t crc32;
  };
  enum class State { kOpen, kFailed, kCommitted, kMovedFrom };

  RouteWriter() = default;
  Expected<void> writeBytes(std::span<const std::uint8_t> bytes, const char* what);
  Error fail(std::string message);
  void release();

  std::filesystem::path route_path_;
  std::filesystem::path temp_path_;
  int fd_ = -1;
  State state_ = State::kMovedFrom;
  RouteHeaderInfo info_;
  std::uint64_t offset_bytes_ = 0;  // bytes written so far = offset of the next record
  double last_distance_m_ = 0.0;
  std::vector<IndexEntry> index_;
  std::vector<std::uint8_t> record_;   // reused per record: bounded by one reference
  std::vector<std::uint8_t> encoded_;  // reused PNG buffer
};

// Reads a committed route. open() validates the whole file; afterwards the
// pose table is in memory and images are read one record at a time.
//
// Memory bound: 64 bytes per reference (pose table and index) plus,
// during open() and each loadImages(), one record's encoded bytes (at most
// one reference's images, about 0.3 MB raw at 720x128x3 + 360x64) and that
// reference's decoded images. No image data is kept by the reader.
class RouteReader {
 public:
  static Expected<RouteReader> open(const std::filesystem::path& route_file);

  RouteReader(RouteReader&& other) noexcept;
  RouteReader& operator=(RouteReader&& other) noexcept;
  RouteReader(const RouteReader&) = delete;
  RouteReader& operator=(const RouteReader&) = delete;
  ~RouteReader();

  const std::filesystem::path& path() const { return path_; }
  const RouteHeader& header() const { return header_; }
  std::size_t count() const { return meta_.size(); }
  const RouteReferenceMeta& meta(std::size_t i) const { return meta_.at(i); }
  const std::vector<RouteReferenceMeta>& metas() const { return meta_; }
  RouteRecordSpan recordSpan(std::size_t i) const;
  // Decoded bytes of one reference's images (sum of width*height*channels).
  std::size_t bytesPerReference() const;

  // Reads, re-checks (the medium may have changed since open()) and decodes
  // reference i's images into `out`, one cv::Mat per RouteImageSpec, freshly
  // allocated. Safe to call from several threads at once: it uses pread on
  // the shared descriptor and call-local buffers.
  Expected<void> loadImages(std::size_t i, std::vector<cv::Mat>& out) const;

 private:
  struct IndexEntry {
    std::uint64_t offset_bytes;
    std::uint32_t size_bytes;
    std::uint32_t crc32;
  };

  RouteReader() = default;
  Expected<void> readRecord(std::size_t i, std::vector<std::uint8_t>& buffer) const;

  std::filesystem::path path_;
  int fd_ = -1;
  RouteHeader header_;
  std::vector<RouteReferenceMeta> meta_;
  std::vector<IndexEntry> index_;
};

// Decoded images of a sliding window [first, last] of reference indices.
// Moving the window evicts what falls out and loads only what comes in; at
// most capacity() references are resident at any time, so the decoded image
// memory is bounded by capacity() * reader.bytesPerReference() whatever the
// route length. A plain single-threaded class: the task that owns it runs
// off the control path. `reader` must outlive the cache.
class ReferenceWindowCache {
 public:
  ReferenceWindowCache(const RouteReader& reader, std::size_t capacity = kDefaultReferenceWindowCapacity);

  // Makes exactly [first, last] resident (inclusive, last < reader.count(),
  // last - first + 1 <= capacity()). On a load error the references loaded
  // so far stay resident and the error names the record; calling again
  // retries the missing ones.
  Expected<void> setWindow(std::size_t first, std::size_t last);
  // The window [index - half_width, index + half_width] clipped to the route.
  Expected<void> centreOn(std::size_t index, std::size_t half_width);

  // Decoded images of a resident reference, or nullptr.
  const std::vector<cv::Mat>* find(std::size_t index) const;
  bool contains(std::size_t index) const { return find(index) != nullptr; }

  std::size_t capacity() const { return slots_.size(); }
  bool empty() const { return !has_window_; }
  std::size_t first() const { return first_; }
  std::size_t last() const { return last_; }
  std::size_t residentCount() const;
  // Bytes of pixel data the cache holds now, and the most it ever held.
  std::size_t residentBytes() const;
  std::size_t peakResidentBytes() const { return peak_resident_bytes_; }
  // Number of records decoded so far (to check that moving loads only the new ones).
  std::size_t loadCount() const { return load_count_; }

 private:
  struct Slot {
    bool used = false;
    std::size_t index = 0;
    std::vector<cv::Mat> images;
  };
  const RouteReader* reader_;
  // Reference i lives in slot i % capacity: a contiguous window no longer
  // than the capacity never puts two references into one slot.
  std::vector<Slot> slots_;
  bool has_window_ = false;
  std::size_t first_ = 0;
  std::size_t last_ = 0;
  std::size_t peak_resident_bytes_ = 0;
  std::size_t load_count_ = 0;
};

}  // namespace vigil::app
