// The route file: writer, reader and the reference window cache.
//
// ON-DISK LAYOUT, format version 1
// ================================
// All integers are little-endian, f64 is IEEE-754 binary64 stored as its
// little-endian bit pattern. CRC32 is zlib's crc32 (the ISO-HDLC/PNG/gzip
// polynomial).
//
// offset 0: preamble, 16 bytes, identical in every future version
//   char[8] magic "VIGILRTE"
//   u32     format_version                    (1)
//   u32     crc32 of the 12 bytes above
//   The preamble has its own checksum so that "made by newer firmware" can be
//   told apart from "corrupted" before anything version-specific is parsed.
//
// Then framed records, each
//   u32 tag, u32 payload_bytes, payload, u32 crc32 over tag, payload_bytes and payload
//
// offset 16: header record, tag "RHDR"
//   u32 camera_toml_bytes, byte[camera_toml_bytes]   camera model TOML, verbatim
//   u32 codec                                        RouteImageCodec the writer used
//   u32 image_count K                                (1..16)
//   K x { u32 name_bytes, byte[name_bytes], u32 width_px, u32 height_px, u32 cv_type }
//
// N reference records, tag "RREF", back to back right after the header
//   u32 index                                        0..N-1 in file order
//   u32 image_count                                  (= K)
//   f64 distance_m, f64 x_m, f64 y_m, f64 heading_rad
//   i64 capture_time_ns
//   K x { u32 codec, u32 data_bytes, byte[data_bytes] }
//       raw: height rows of width*channels bytes, no padding; png: a PNG file
//
// index record, tag "RIDX", right after the last reference record
//   u32 reference_count N
//   N x { u64 record_offset, u32 record_bytes (framing included), u32 record_crc32 }
//
// footer, the last 32 bytes of the file
//   char[8] magic "VIGILEND"
//   u64 index_offset, u32 index_record_bytes, u32 reference_count, u32 reserved (0)
//   u32 crc32 of the 28 bytes above
//
// Every byte of the file is covered by exactly one checksum, and open()
// checks that the records tile the file with no gap, so any flipped byte or
// any truncation makes open() fail. A file without a valid footer is one
// whose writing never finished.
//
// IMAGE CODEC: PNG at zlib level 1 by default. Measured with OpenCV 4.6 on
// one x86 core, -O2, on this project's equirectangular test image
// (shared/data/equirect-hdri-blender/interior_srgb8.png) cut to panorama
// bands, with 0-2 grey levels of sensor-like noise added:
//   one reference (360x64 grey + 720x128 colour), 2000 references:
//     raw:   299,612 B per reference on disk, append 0.14 ms, load 0.10 ms
//     PNG-1: 144,838 B per reference on disk, append 5.7 ms,  load 3.1 ms
//   without noise PNG-1 takes 29-51 % of raw; PNG-6 saves only 3-5 points
//   more for 5x the encode time, so level 1.
// Teaching stores a reference every <= 35 cm, i.e. a few per second, so the
// encode costs the io task a few per cent of a core; patrol decodes one
// reference per 35 cm driven, off the control path. In exchange the route is
// half the size on the SD card and open(), which reads and checksums the
// whole file, reads half as much (2000 references: 0.29 GB, opened in
// 0.43 s from an uncached VM disk, against 0.60 GB and 1.2 s raw; expect
// several seconds for either on an SD card at 40-80 MB/s). Raw stays
// available (RouteImageCodec::kRaw) for hosts where CPU is scarcer than
// storage; the reader accepts either, per image.
#include "vigil/app/route_store.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <system_error>
#include <utility>

#include <opencv2/imgcodecs.hpp>

namespace vigil::app {
namespace {

constexpr std::array<char, 8> kMagic = {'V', 'I', 'G', 'I', 'L', 'R', 'T', 'E'};
constexpr std::array<char, 8> kFooterMagic = {'V', 'I', 'G', 'I', 'L', 'E', 'N', 'D'};
constexpr std::size_t kPreambleBytes = 16;
constexpr std::size_t kFrameBytes = 12;  // tag + payload_bytes + crc32
constexpr std::size_t kFooterBytes = 32;
constexpr std::size_t kIndexEntryBytes = 16;
constexpr std::size_t kReferenceFixedBytes = 4 + 4 + 4 * 8 + 8;
constexpr std::size_t kMaxImagesPerReference = 16;
constexpr int kMaxImageSidePx = 16384;
// Sanity limits that keep a corrupted length field from making us allocate
// gigabytes before the checksum has had a chance to reject it.
constexpr std::size_t kMaxHeaderPayloadBytes = 16u << 20;
constexpr std::size_t kMaxRecordBytes = 256u << 20;
constexpr int kPngCompressionLevel = 1;

constexpr std::uint32_t makeTag(char a, char b, char c, char d) {
  return static_cast<std::uint32_t>(static_cast<unsigned char>(a)) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(b)) << 8) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(c)) << 16) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(d)) << 24);
}
constexpr std::uint32_t kTagHeader = makeTag('R', 'H', 'D', 'R');
constexpr std::uint32_t kTagReference = makeTag('R', 'R', 'E', 'F');
constexpr std::uint32_t kTagIndex = makeTag('R', 'I', 'D', 'X');

std::string errnoText(int err) {
  return std::error_code(err, std::generic_category()).message();
}

std::uint32_t crc32Of(std::span<const std::uint8_t> bytes) {
  return static_cast<std::uint32_t>(::crc32_z(0UL, bytes.data(), bytes.size()));
}

// ---- little-endian encoding ------------------------------------------------

class ByteSink {
 public:
  explicit ByteSink(std::vector<std::uint8_t>& out) : out_(out) {}
  void u32(std::uint32_t v) {
    for (int s = 0; s < 32; s += 8) out_.push_back(static_cast<std::uint8_t>(v >> s));
  }
  void u64(std::uint64_t v) {
    for (int s = 0; s < 64; s += 8) out_.push_back(static_cast<std::uint8_t>(v >> s));
  }
  void i64(std::int64_t v) { u64(static_cast<std::uint64_t>(v)); }
  void f64(double v) { u64(std::bit_cast<std::uint64_t>(v)); }
  void bytes(const void* data, std::size_t n) {
    const auto* p = static_cast<const std::uint8_t*>(data);
    out_.insert(out_.end(), p, p + n);
  }
  void chars(std::span<const char> s) { bytes(s.data(), s.size()); }
  std::size_t size() const { return out_.size(); }
  void patchU32(std::size_t at, std::uint32_t v) {
    for (std::size_t k = 0; k < 4; ++k) out_[at + k] = static_cast<std::uint8_t>(v >> (8 * k));
  }

 private:
  std::vector<std::uint8_t>& out_;
};

// Bounds-checked reading; once a read runs past the end every later read
// returns zero and ok() is false, so parsers check once at the end.
class ByteSource {
 public:
  explicit ByteSource(std::span<const std::uint8_t> in) : in_(in) {}
  std::uint32_t u32() {
    std::uint32_t v = 0;
    if (const auto* p = take(4)) {
      for (std::size_t k = 0; k < 4; ++k) v |= static_cast<std::uint32_t>(p[k]) << (8 * k);
    }
    return v;
  }
  std::uint64_t u64() {
    std::uint64_t v = 0;
    if (const auto* p = take(8)) {
      for (std::size_t k = 0; k < 8; ++k) v |= static_cast<std::uint64_t>(p[k]) << (8 * k);
    }
    return v;
  }
  std::int64_t i64() { return static_cast<std::int64_t>(u64()); }
  double f64() { return std::bit_cast<double>(u64()); }
  std::span<const std::uint8_t> bytes(std::size_t n) {
    const auto* p = take(n);
    return p != nullptr ? std::span<const std::uint8_t>(p, n) : std::span<const std::uint8_t>();
  }
  bool ok() const { return ok_; }
  std::size_t remaining() const { return ok_ ? in_.size() - pos_ : 0; }

 private:
  const std::uint8_t* take(std::size_t n) {
    if (!ok_ || n > in_.size() - pos_) {
      ok_ = false;
      return nullptr;
    }
    const auto* p = in_.data() + pos_;
    pos_ += n;
    return p;
  }
  std::span<const std::uint8_t> in_;
  std::size_t pos_ = 0;
  bool ok_ = true;
};

// ---- image specs -----------------------------------------------------------

bool supportedType(int cv_type) {
  return cv_type == CV_8UC1 || cv_type == CV_8UC3 || cv_type == CV_8UC4;
}

std::size_t rawBytes(const RouteImageSpec& spec) {
  return static_cast<std::size_t>(spec.width_px) * static_cast<std::size_t>(spec.height_px) *
         static_cast<std::size_t>(CV_MAT_CN(spec.cv_type));
}

// Empty when valid, else what is wrong.
std::string checkInfo(const RouteHeaderInfo& info) {
  if (info.codec != RouteImageCodec::kRaw && info.codec != RouteImageCodec::kPng) {
    return "unknown image codec " + std::to_string(static_cast<std::uint32_t>(info.codec));
  }
  if (info.images.empty()) return "no image specs (a reference needs at least one image)";
  if (info.images.size() > kMaxImagesPerReference) {
    return std::to_string(info.images.size()) + " images per reference (at most " +
           std::to_string(kMaxImagesPerReference) + ")";
  }
  std::size_t record_raw = 0;
  for (const auto& spec : info.images) {
    if (spec.name.empty() || spec.name.size() > 255) return "image spec name must be 1..255 bytes";
    if (spec.width_px < 1 || spec.height_px < 1 || spec.width_px > kMaxImageSidePx ||
        spec.height_px > kMaxImageSidePx) {
      return "image '" + spec.name + "' has size " + std::to_string(spec.width_px) + "x" +
             std::to_string(spec.height_px) + " (each side 1.." + std::to_string(kMaxImageSidePx) + ")";
    }
    if (!supportedType(spec.cv_type)) {
      return "image '" + spec.name + "' has OpenCV type " + std::to_string(spec.cv_type) +
             " (supported: CV_8UC1, CV_8UC3, CV_8UC4)";
    }
    record_raw += rawBytes(spec);
  }
  if (record_raw > kMaxRecordBytes / 2) return "images of one reference exceed the record size limit";
  return {};
}

// PNG signature and the IHDR size, checked at open() so that a record whose
// image disagrees with the header is refused before patrol starts, without
// decoding every image.
std::string checkPngHeader(std::span<const std::uint8_t> png, const RouteImageSpec& spec) {
  static constexpr std::array<std::uint8_t, 8> kSignature = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (png.size() < 33 || !std::equal(kSignature.begin(), kSignature.end(), png.begin())) {
    return "image '" + spec.name + "' is not a PNG";
  }
  auto be32 = [&](std::size_t at) {
    return (static_cast<std::uint32_t>(png[at]) << 24) | (static_cast<std::uint32_t>(png[at + 1]) << 16) |
           (static_cast<std::uint32_t>(png[at + 2]) << 8) | static_cast<std::uint32_t>(png[at + 3]);
  };
  if (be32(16) != static_cast<std::uint32_t>(spec.width_px) ||
      be32(20) != static_cast<std::uint32_t>(spec.height_px)) {
    return "image '" + spec.name + "' is " + std::to_string(be32(16)) + "x" + std::to_string(be32(20)) +
           ", the header says " + std::to_string(spec.width_px) + "x" + std::to_string(spec.height_px);
  }
  return {};
}

struct ImageView {
  RouteImageCodec codec;
  std::span<const std::uint8_t> data;
};

// Parses one framed reference record (CRC already checked). Empty string
// when the record is well formed.
std::string parseReference(std::span<const std::uint8_t> record, const RouteHeaderInfo& info,
                           RouteReferenceMeta& meta, std::vector<ImageView>* images) {
  ByteSource in(record.subspan(8, record.size() - kFrameBytes));
  meta.index = in.u32();
  const std::uint32_t image_count = in.u32();
  meta.distance_m = in.f64();
  meta.x_m = in.f64();
  meta.y_m = in.f64();
  meta.heading_rad = in.f64();
  meta.capture_time_ns = in.i64();
  if (!in.ok()) return "too short";
  if (image_count != info.images.size()) {
    return std::to_string(image_count) + " images, the header says " + std::to_string(info.images.size());
  }
  if (!std::isfinite(meta.distance_m) || !std::isfinite(meta.x_m) || !std::isfinite(meta.y_m) ||
      !std::isfinite(meta.heading_rad)) {
    return "pose is not finite";
  }
  if (images != nullptr) images->clear();
  for (const auto& spec : info.images) {
    const auto codec = static_cast<RouteImageCodec>(in.u32());
    const std::uint32_t n = in.u32();
    const auto data = in.bytes(n);
    if (!in.ok()) return "image '" + spec.name + "' runs past the record";
    if (codec == RouteImageCodec::kRaw) {
      if (n != rawBytes(spec)) {
        return "raw image '" + spec.name + "' has " + std::to_string(n) + " bytes, expected " +
               std::to_string(rawBytes(spec));
      }
    } else if (codec == RouteImageCodec::kPng) {
      if (auto why = checkPngHeader(data, spec); !why.empty()) return why;
    } else {
      return "image '" + spec.name + "' has unknown codec " +
             std::to_string(static_cast<std::uint32_t>(codec));
    }
    if (images != nullptr) images->push_back({codec, data});
  }
  if (in.remaining() != 0) return std::to_string(in.remaining()) + " trailing bytes";
  return {};
}

// ---- POSIX helpers ---------------------------------------------------------

// Writes all of `bytes`, retrying short writes and EINTR. Returns 0 or errno.
int writeAll(int fd, std::span<const std::uint8_t> bytes) {
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    if (n == 0) return EIO;
    done += static_cast<std::size_t>(n);
  }
  return 0;
}

// Reads exactly out.size() bytes at `offset`. Returns 0, errno, or -1 for
// end of file.
int preadAll(int fd, std::span<std::uint8_t> out, std::uint64_t offset) {
  std::size_t done = 0;
  while (done < out.size()) {
    const ssize_t n = ::pread(fd, out.data() + done, out.size() - done, static_cast<off_t>(offset + done));
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    if (n == 0) return -1;
    done += static_cast<std::size_t>(n);
  }
  return 0;
}

int fsyncDirectoryOf(const std::filesystem::path& file) {
  auto dir = file.parent_path();
  if (dir.empty()) dir = ".";
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0) return errno;
  int err = 0;
  if (::fsync(dfd) != 0) err = errno;
  ::close(dfd);
  return err;
}

}  // namespace

// ============================================================================
// RouteWriter
// ============================================================================

std::filesystem::path RouteWriter::tempPathFor(const std::filesystem::path& route_file) {
  auto temp = route_file;
  temp += ".tmp";
  return temp;
}

Expected<RouteWriter> RouteWriter::create(const std::filesystem::path& route_file,
                                          std::string camera_config_toml, RouteHeaderInfo info) {
  const std::string prefix = "route file " + route_file.string() + ": ";
  if (auto why = checkInfo(info); !why.empty()) return makeError(prefix + why);
  if (camera_config_toml.size() > kMaxHeaderPayloadBytes / 2) {
    return makeError(prefix + "camera configuration of " + std::to_string(camera_config_toml.size()) +
                     " bytes is too large");
  }

  RouteWriter w;
  w.route_path_ = route_file;
  w.temp_path_ = tempPathFor(route_file);
  // No O_TRUNC: a temp file left by a killed writer is stale and may be
  // overwritten, but one that a live writer holds must not be; the lock
  // tells them apart, and the truncate comes only after it.
  w.fd_ = ::open(w.temp_path_.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC, 0644);
  if (w.fd_ < 0) {
    const int err = errno;
    return makeError(prefix + "cannot create " + w.temp_path_.string() + ": " + errnoText(err));
  }
  if (::flock(w.fd_, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    ::close(w.fd_);
    w.fd_ = -1;  // not ours to remove: w stays kMovedFrom
    if (err == EWOULDBLOCK) return makeError(prefix + "another writer is already teaching this route");
    return makeError(prefix + "cannot lock " + w.temp_path_.string() + ": " + errnoText(err));
  }
  w.state_ = State::kOpen;
  if (::ftruncate(w.fd_, 0) != 0) {
    const int err = errno;
    return w.fail(prefix + "cannot truncate " + w.temp_path_.string() + ": " + errnoText(err));
  }
  w.info_ = std::move(info);

  std::vector<std::uint8_t> head;
  ByteSink out(head);
  out.chars(kMagic);
  out.u32(kRouteFormatVersion);
  out.u32(crc32Of(head));

  const std::size_t frame_at = out.size();
  out.u32(kTagHeader);
  out.u32(0);  // payload_bytes, patched below
  out.u32(static_cast<std::uint32_t>(camera_config_toml.size()));
  out.bytes(camera_config_toml.data(), camera_config_toml.size());
  out.u32(static_cast<std::uint32_t>(w.info_.codec));
  out.u32(static_cast<std::uint32_t>(w.info_.images.size()));
  for (const auto& spec : w.info_.images) {
    out.u32(static_cast<std::uint32_t>(spec.name.size()));
    out.bytes(spec.name.data(), spec.name.size());
    out.u32(static_cast<std::uint32_t>(spec.width_px));
    out.u32(static_cast<std::uint32_t>(spec.height_px));
    out.u32(static_cast<std::uint32_t>(spec.cv_type));
  }
  out.patchU32(frame_at + 4, static_cast<std::uint32_t>(out.size() - frame_at - 8));
  out.u32(crc32Of(std::span<const std::uint8_t>(head).subspan(frame_at)));

  if (auto r = w.writeBytes(head, "header"); !r) return r.error();
  return w;
}

RouteWriter::RouteWriter(RouteWriter&& other) noexcept
    : route_path_(std::move(other.route_path_)),
      temp_path_(std::move(other.temp_path_)),
      fd_(std::exchange(other.fd_, -1)),
      state_(std::exchange(other.state_, State::kMovedFrom)),
      info_(std::move(other.info_)),
      offset_bytes_(other.offset_bytes_),
      last_distance_m_(other.last_distance_m_),
      index_(std::move(other.index_)),
      record_(std::move(other.record_)),
      encoded_(std::move(other.encoded_)) {}

RouteWriter& RouteWriter::operator=(RouteWriter&& other) noexcept {
  if (this != &other) {
    release();
    route_path_ = std::move(other.route_path_);
    temp_path_ = std::move(other.temp_path_);
    fd_ = std::exchange(other.fd_, -1);
    state_ = std::exchange(other.state_, State::kMovedFrom);
    info_ = std::move(other.info_);
    offset_bytes_ = other.offset_bytes_;
    last_distance_m_ = other.last_distance_m_;
    index_ = std::move(other.index_);
    record_ = std::move(other.record_);
    encoded_ = std::move(other.encoded_);
  }
  return *this;
}

RouteWriter::~RouteWriter() {
  release();
}

void RouteWriter::release() {
  // An uncommitted route must leave no trace; the previous route was never
  // touched. (After a kill the temp file stays; the next create() reuses it.)
  // Unlink while still holding the lock: after the close another writer may
  // own a file of that name.
  if (state_ == State::kOpen || state_ == State::kFailed) ::unlink(temp_path_.c_str());
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
  }
  state_ = State::kMovedFrom;
}

Error RouteWriter::fail(std::string message) {
  state_ = State::kFailed;
  return makeError(std::move(message));
}

Expected<void> RouteWriter::writeBytes(std::span<const std::uint8_t> bytes, const char* what) {
  if (const int err = writeAll(fd_, bytes); err != 0) {
    return fail("route file " + route_path_.string() + ": writing " + what + " to " + temp_path_.string() +
                " failed: " + errnoText(err));
  }
  offset_bytes_ += bytes.size();
  return {};
}

Expected<void> RouteWriter::append(const RouteReferenceMeta& meta, std::span<const cv::Mat> images) {
  const std::string prefix = "route file " + route_path_.string() + ": ";
  if (state_ != State::kOpen) {
    return makeError(prefix + (state_ == State::kCommitted ? "append after commit"
                                                           : "append after an earlier write error"));
  }
  const std::string ref = "reference " + std::to_string(index_.size()) + ": ";
  // Wrong input is refused without poisoning the writer: the caller may
  // skip the frame and go on teaching.
  if (meta.index != index_.size()) {
    return makeError(prefix + ref + "meta.index is " + std::to_string(meta.index));
  }
  if (!std::isfinite(meta.distance_m) || !std::isfinite(meta.x_m) || !std::isfinite(meta.y_m) ||
      !std::isfinite(meta.heading_rad)) {
    return makeError(prefix + ref + "pose is not finite");
  }
  if (!index_.empty() && meta.distance_m < last_distance_m_) {
    return makeError(prefix + ref + "distance " + std::to_string(meta.distance_m) +
                     " m is less than the previous " + std::to_string(last_distance_m_) + " m");
  }
  if (images.size() != info_.images.size()) {
    return makeError(prefix + ref + std::to_string(images.size()) + " images, the header declares " +
                     std::to_string(info_.images.size()));
  }
  for (std::size_t k = 0; k < images.size(); ++k) {
    const auto& spec = info_.images[k];
    const auto& m = images[k];
    if (m.cols != spec.width_px || m.rows != spec.height_px || m.type() != spec.cv_type || m.dims != 2) {
      return makeError(prefix + ref + "image '" + spec.name + "' is " + std::to_string(m.cols) + "x" +
                       std::to_string(m.rows) + " type " + std::to_string(m.type()) + ", expected " +
                       std::to_string(spec.width_px) + "x" + std::to_string(spec.height_px) + " type " +
                       std::to_string(spec.cv_type));
    }
  }

  record_.clear();
  ByteSink out(record_);
  out.u32(kTagReference);
  out.u32(0);  // payload_bytes, patched below
  out.u32(meta.index);
  out.u32(static_cast<std::uint32_t>(images.size()));
  out.f64(meta.distance_m);
  out.f64(meta.x_m);
  out.f64(meta.y_m);
  out.f64(meta.heading_rad);
  out.i64(meta.capture_time_ns);
  for (std::size_t k = 0; k < images.size(); ++k) {
    const auto& m = images[k];
    out.u32(static_cast<std::uint32_t>(info_.codec));
    if (info_.codec == RouteImageCodec::kRaw) {
      const auto row_bytes = static_cast<std::size_t>(m.cols) * m.elemSize();
      out.u32(static_cast<std::uint32_t>(row_bytes * static_cast<std::size_t>(m.rows)));
      for (int y = 0; y < m.rows; ++y) out.bytes(m.ptr(y), row_bytes);  // ROIs are not continuous
    } else {
      bool encoded = false;
      try {
        encoded = cv::imencode(".png", m, encoded_, {cv::IMWRITE_PNG_COMPRESSION, kPngCompressionLevel});
      } catch (const cv::Exception& e) {
        return makeError(prefix + ref + "PNG encoding of '" + info_.images[k].name + "' failed: " + e.what());
      }
      if (!encoded) return makeError(prefix + ref + "PNG encoding of '" + info_.images[k].name + "' failed");
      out.u32(static_cast<std::uint32_t>(encoded_.size()));
      out.bytes(encoded_.data(), encoded_.size());
    }
  }
  if (record_.size() + 4 > kMaxRecordBytes) return makeError(prefix + ref + "record too large");
  out.patchU32(4, static_cast<std::uint32_t>(record_.size() - 8));
  const std::uint32_t crc = crc32Of(record_);
  out.u32(crc);

  const IndexEntry entry{offset_bytes_, static_cast<std::uint32_t>(record_.size()), crc};
  const std::string what = "reference " + std::to_string(meta.index);
  if (auto r = writeBytes(record_, what.c_str()); !r) return r;
  index_.push_back(entry);
  last_distance_m_ = meta.distance_m;
  return {};
}

Expected<void> RouteWriter::commit() {
  const std::string prefix = "route file " + route_path_.string() + ": ";
  if (state_ != State::kOpen) {
    return makeError(prefix + (state_ == State::kCommitted ? "already committed"
                                                           : "cannot commit after an earlier write error"));
  }
  if (index_.empty()) return makeError(prefix + "no references taught; the previous route is kept");

  record_.clear();
  ByteSink out(record_);
  out.u32(kTagIndex);
  out.u32(static_cast<std::uint32_t>(4 + index_.size() * kIndexEntryBytes));
  out.u32(static_cast<std::uint32_t>(index_.size()));
  for (const auto& e : index_) {
    out.u64(e.offset_bytes);
    out.u32(e.size_bytes);
    out.u32(e.crc32);
  }
  out.u32(crc32Of(record_));
  const std::uint64_t index_offset = offset_bytes_;
  const auto index_bytes = static_cast<std::uint32_t>(record_.size());

  const std::size_t footer_at = out.size();
  out.chars(kFooterMagic);
  out.u64(index_offset);
  out.u32(index_bytes);
  out.u32(static_cast<std::uint32_t>(index_.size()));
  out.u32(0);
  out.u32(crc32Of(std::span<const std::uint8_t>(record_).subspan(footer_at)));
  if (auto r = writeBytes(record_, "index and footer"); !r) return r;

  // Data on the medium before the name points at it: otherwise a power cut
  // after the rename could leave the route name on a file with holes.
  if (::fsync(fd_) != 0) {
    const int err = errno;
    return fail(prefix + "fsync of " + temp_path_.string() + " failed: " + errnoText(err));
  }
  // Rename while still holding the lock, so that no second writer can open
  // and truncate this file between our close and the rename.
  if (::rename(temp_path_.c_str(), route_path_.c_str()) != 0) {
    const int err = errno;
    return fail(prefix + "rename of " + temp_path_.string() + " failed: " + errnoText(err));
  }
  state_ = State::kCommitted;
  const int fd = std::exchange(fd_, -1);
  const int close_err = ::close(fd) != 0 ? errno : 0;
  // The rename itself is durable only once the directory is.
  if (const int err = fsyncDirectoryOf(route_path_); err != 0) {
    return makeError(prefix + "fsync of its directory failed (the new route may not survive a power cut): " +
                     errnoText(err));
  }
  if (close_err != 0) return makeError(prefix + "close after commit failed: " + errnoText(close_err));
  return {};
}

// ============================================================================
// RouteReader
// ============================================================================

RouteReader::RouteReader(RouteReader&& other) noexcept
    : path_(std::move(other.path_)),
      fd_(std::exchange(other.fd_, -1)),
      header_(std::move(other.header_)),
      meta_(std::move(other.meta_)),
      index_(std::move(other.index_)) {}

RouteReader& RouteReader::operator=(RouteReader&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    path_ = std::move(other.path_);
    fd_ = std::exchange(other.fd_, -1);
    header_ = std::move(other.header_);
    meta_ = std::move(other.meta_);
    index_ = std::move(other.index_);
  }
  return *this;
}

RouteReader::~RouteReader() {
  if (fd_ >= 0) ::close(fd_);
}

Expected<RouteReader> RouteReader::open(const std::filesystem::path& route_file) {
  const std::string prefix = "route file " + route_file.string() + ": ";
  RouteReader r;
  r.path_ = route_file;
  r.fd_ = ::open(route_file.c_str(), O_RDONLY | O_CLOEXEC);
  if (r.fd_ < 0) {
    const int err = errno;
    return makeError(prefix + "cannot open: " + errnoText(err));
  }
  struct stat st {};
  if (::fstat(r.fd_, &st) != 0) {
    const int err = errno;
    return makeError(prefix + "cannot stat: " + errnoText(err));
  }
  if (!S_ISREG(st.st_mode)) return makeError(prefix + "not a regular file");
  const auto file_bytes = static_cast<std::uint64_t>(st.st_size);
  // One sequential pass over the whole file follows; tell the kernel so it
  // reads ahead.
  (void)::posix_fadvise(r.fd_, 0, 0, POSIX_FADV_SEQUENTIAL);

  auto readAt = [&](std::span<std::uint8_t> out, std::uint64_t offset,
                    const std::string& what) -> std::optional<Error> {
    const int err = preadAll(r.fd_, out, offset);
    if (err == 0) return std::nullopt;
    if (err < 0) return makeError(prefix + what + " ends early (file truncated)");
    return makeError(prefix + "reading " + what + " failed: " + errnoText(err));
  };

  // Preamble: magic and version first, so that a newer file is named as such.
  if (file_bytes < kPreambleBytes) {
    return makeError(prefix + "too short to be a route file (" + std::to_string(file_bytes) + " bytes)");
  }
  std::array<std::uint8_t, kPreambleBytes> pre{};
  if (auto e = readAt(pre, 0, "preamble")) return *e;
  if (!std::equal(kMagic.begin(), kMagic.end(), pre.begin(),
                  [](char a, std::uint8_t b) { return static_cast<std::uint8_t>(a) == b; })) {
    return makeError(prefix + "not a Vigil route file (bad magic)");
  }
  ByteSource pre_in(std::span<const std::uint8_t>(pre).subspan(8));
  const std::uint32_t version = pre_in.u32();
  const std::uint32_t pre_crc = pre_in.u32();
  if (crc32Of(std::span<const std::uint8_t>(pre).first(12)) != pre_crc) {
    return makeError(prefix + "preamble checksum mismatch (corrupted)");
  }
  if (version != kRouteFormatVersion) {
    if (version > kRouteFormatVersion) {
      return makeError(prefix + "format version " + std::to_string(version) +
                       " is newer than this firmware reads (" + std::to_string(kRouteFormatVersion) +
                       "); update the firmware or teach the route again");
    }
    return makeError(prefix + "invalid format version " + std::to_string(version));
  }
  r.header_.format_version = version;

  // Footer: without it the writer never finished (or the file was cut).
  if (file_bytes < kPreambleBytes + 2 * kFrameBytes + kFooterBytes) {
    return makeError(prefix + "no valid footer: the file is truncated or was never committed");
  }
  std::array<std::uint8_t, kFooterBytes> foot{};
  if (auto e = readAt(foot, file_bytes - kFooterBytes, "footer")) return *e;
  ByteSource foot_in(std::span<const std::uint8_t>(foot).subspan(8));
  const std::uint64_t index_offset = foot_in.u64();
  const std::uint32_t index_bytes = foot_in.u32();
  const std::uint32_t reference_count = foot_in.u32();
  (void)foot_in.u32();  // reserved
  const std::uint32_t foot_crc = foot_in.u32();
  if (!std::equal(kFooterMagic.begin(), kFooterMagic.end(), foot.begin(),
                  [](char a, std::uint8_t b) { return static_cast<std::uint8_t>(a) == b; }) ||
      crc32Of(std::span<const std::uint8_t>(foot).first(28)) != foot_crc) {
    return makeError(prefix + "no valid footer: the file is truncated or was never committed");
  }
  if (index_bytes != kFrameBytes + 4 + std::uint64_t{reference_count} * kIndexEntryBytes ||
      index_offset < kPreambleBytes + kFrameBytes ||
      index_offset + index_bytes + kFooterBytes != file_bytes) {
    return makeError(prefix + "footer does not describe this file (index at " + std::to_string(index_offset) +
                     ", " + std::to_string(index_bytes) + " bytes, file " + std::to_string(file_bytes) +
                     " bytes)");
  }

  // Header record.
  std::vector<std::uint8_t> buf(8);
  if (auto e = readAt(buf, kPreambleBytes, "header")) return *e;
  {
    ByteSource frame(buf);
    const std::uint32_t tag = frame.u32();
    const std::uint32_t payload = frame.u32();
    if (tag != kTagHeader || payload > kMaxHeaderPayloadBytes ||
        kPreambleBytes + kFrameBytes + payload > index_offset) {
      return makeError(prefix + "header record is malformed (corrupted)");
    }
    buf.resize(kFrameBytes + payload);
  }
  if (auto e = readAt(buf, kPreambleBytes, "header")) return *e;
  {
    ByteSource crc_in(std::span<const std::uint8_t>(buf).last(4));
    if (crc32Of(std::span<const std::uint8_t>(buf).first(buf.size() - 4)) != crc_in.u32()) {
      return makeError(prefix + "header checksum mismatch (torn or corrupted)");
    }
    ByteSource in(std::span<const std::uint8_t>(buf).subspan(8, buf.size() - kFrameBytes));
    const auto toml = in.bytes(in.u32());
    r.header_.camera_config_toml.assign(toml.begin(), toml.end());
    r.header_.info.codec = static_cast<RouteImageCodec>(in.u32());
    const std::uint32_t image_count = in.u32();
    if (!in.ok() || image_count > kMaxImagesPerReference) return makeError(prefix + "header is malformed");
    for (std::uint32_t k = 0; k < image_count; ++k) {
      RouteImageSpec spec;
      const auto name = in.bytes(in.u32());
      spec.name.assign(name.begin(), name.end());
      spec.width_px = static_cast<int>(std::min<std::uint32_t>(in.u32(), kMaxImageSidePx + 1));
      spec.height_px = static_cast<int>(std::min<std::uint32_t>(in.u32(), kMaxImageSidePx + 1));
      spec.cv_type = static_cast<int>(std::min<std::uint32_t>(in.u32(), 0xffff));
      r.header_.info.images.push_back(std::move(spec));
    }
    if (!in.ok() || in.remaining() != 0) return makeError(prefix + "header is malformed");
    if (auto why = checkInfo(r.header_.info); !why.empty()) return makeError(prefix + "header: " + why);
  }
  const std::uint64_t first_record_offset = kPreambleBytes + buf.size();

  // Index record.
  buf.resize(index_bytes);
  if (auto e = readAt(buf, index_offset, "index")) return *e;
  {
    ByteSource in(buf);
    const std::uint32_t tag = in.u32();
    const std::uint32_t payload = in.u32();
    ByteSource crc_in(std::span<const std::uint8_t>(buf).last(4));
    if (tag != kTagIndex || payload != index_bytes - kFrameBytes ||
        crc32Of(std::span<const std::uint8_t>(buf).first(buf.size() - 4)) != crc_in.u32()) {
      return makeError(prefix + "index checksum mismatch (torn or corrupted)");
    }
    if (in.u32() != reference_count) return makeError(prefix + "index and footer disagree on the count");
    r.index_.reserve(reference_count);
    for (std::uint32_t i = 0; i < reference_count; ++i) {
      IndexEntry e{};
      e.offset_bytes = in.u64();
      e.size_bytes = in.u32();
      e.crc32 = in.u32();
      r.index_.push_back(e);
    }
  }

  // Every record, in order: they must tile [first_record_offset,
  // index_offset) exactly and each must pass its checksum. One record is
  // in memory at a time.
  r.meta_.reserve(reference_count);
  std::uint64_t expected_offset = first_record_offset;
  for (std::size_t i = 0; i < r.index_.size(); ++i) {
    const auto& e = r.index_[i];
    const std::string rec = "record " + std::to_string(i);
    if (e.offset_bytes != expected_offset || e.size_bytes < kFrameBytes + kReferenceFixedBytes ||
        e.size_bytes > kMaxRecordBytes || e.offset_bytes + e.size_bytes > index_offset) {
      return makeError(prefix + rec + " is misplaced in the index (corrupted)");
    }
    if (auto read = r.readRecord(i, buf); !read) return read.error();
    RouteReferenceMeta meta;
    if (auto why = parseReference(buf, r.header_.info, meta, nullptr); !why.empty()) {
      return makeError(prefix + rec + " is malformed: " + why);
    }
    if (meta.index != i) {
      return makeError(prefix + rec + " carries index " + std::to_string(meta.index));
    }
    if (i > 0 && meta.distance_m < r.meta_.back().distance_m) {
      return makeError(prefix + rec + " goes back along the route");
    }
    r.meta_.push_back(meta);
    expected_offset += e.size_bytes;
  }
  if (expected_offset != index_offset) {
    return makeError(prefix + std::to_string(index_offset - expected_offset) +
                     " unindexed bytes before the index (corrupted)");
  }
  (void)::posix_fadvise(r.fd_, 0, 0, POSIX_FADV_RANDOM);  // patrol reads records on demand
  return r;
}

Expected<void> RouteReader::readRecord(std::size_t i, std::vector<std::uint8_t>& buffer) const {
  const auto& e = index_[i];
  const std::string prefix = "route file " + path_.string() + ": record " + std::to_string(i);
  buffer.resize(e.size_bytes);
  if (const int err = preadAll(fd_, buffer, e.offset_bytes); err != 0) {
    if (err < 0) return makeError(prefix + " ends early (file truncated)");
    return makeError(prefix + " cannot be read: " + errnoText(err));
  }
  ByteSource frame(buffer);
  const std::uint32_t tag = frame.u32();
  const std::uint32_t payload = frame.u32();
  ByteSource crc_in(std::span<const std::uint8_t>(buffer).last(4));
  const std::uint32_t stored_crc = crc_in.u32();
  if (tag != kTagReference || payload != e.size_bytes - kFrameBytes ||
      crc32Of(std::span<const std::uint8_t>(buffer).first(buffer.size() - 4)) != stored_crc) {
    return makeError(prefix + " checksum mismatch (torn or corrupted)");
  }
  if (stored_crc != e.crc32) return makeError(prefix + " does not match the index (corrupted)");
  return {};
}

RouteRecordSpan RouteReader::recordSpan(std::size_t i) const {
  const auto& e = index_.at(i);
  return {e.offset_bytes, e.size_bytes};
}

std::size_t RouteReader::bytesPerReference() const {
  std::size_t n = 0;
  for (const auto& spec : header_.info.images) n += rawBytes(spec);
  return n;
}

Expected<void> RouteReader::loadImages(std::size_t i, std::vector<cv::Mat>& out) const {
  const std::string prefix = "route file " + path_.string() + ": record " + std::to_string(i);
  if (i >= index_.size()) {
    return makeError(prefix + " does not exist (the route has " + std::to_string(index_.size()) +
                     " references)");
  }
  std::vector<std::uint8_t> buffer;
  if (auto read = readRecord(i, buffer); !read) return read;
  RouteReferenceMeta meta;
  std::vector<ImageView> views;
  if (auto why = parseReference(buffer, header_.info, meta, &views); !why.empty()) {
    return makeError(prefix + " is malformed: " + why);
  }
  std::vector<cv::Mat> decoded(views.size());
  for (std::size_t k = 0; k < views.size(); ++k) {
    const auto& spec = header_.info.images[k];
    const auto& v = views[k];
    if (v.codec == RouteImageCodec::kRaw) {
      decoded[k].create(spec.height_px, spec.width_px, spec.cv_type);
      std::memcpy(decoded[k].data, v.data.data(), v.data.size());
    } else {
      try {
        decoded[k] = cv::imdecode(cv::_InputArray(v.data.data(), static_cast<int>(v.data.size())),
                                  cv::IMREAD_UNCHANGED);
      } catch (const cv::Exception& ex) {
        return makeError(prefix + ": PNG image '" + spec.name + "' cannot be decoded: " + ex.what());
      }
      if (decoded[k].cols != spec.width_px || decoded[k].rows != spec.height_px ||
          decoded[k].type() != spec.cv_type) {
        return makeError(prefix + ": PNG image '" + spec.name + "' cannot be decoded to " +
                         std::to_string(spec.width_px) + "x" + std::to_string(spec.height_px) + " type " +
                         std::to_string(spec.cv_type));
      }
    }
  }
  out = std::move(decoded);
  return {};
}

// ============================================================================
// ReferenceWindowCache
// ============================================================================

ReferenceWindowCache::ReferenceWindowCache(const RouteReader& reader, std::size_t capacity)
    : reader_(&reader), slots_(std::max<std::size_t>(capacity, 1)) {}

Expected<void> ReferenceWindowCache::setWindow(std::size_t first, std::size_t last) {
  const std::string prefix = "route file " + reader_->path().string() + ": ";
  if (first > last || last >= reader_->count()) {
    return makeError(prefix + "reference window [" + std::to_string(first) + ", " + std::to_string(last) +
                     "] is outside the route's " + std::to_string(reader_->count()) + " references");
  }
  if (last - first + 1 > slots_.size()) {
    return makeError(prefix + "reference window of " + std::to_string(last - first + 1) +
                     " exceeds the cache capacity of " + std::to_string(slots_.size()));
  }
  // Evict first, so that the memory held never exceeds the capacity even
  // while the new references are being decoded.
  for (auto& slot : slots_) {
    if (slot.used && (slot.index < first || slot.index > last)) {
      slot.images.clear();
      slot.images.shrink_to_fit();
      slot.used = false;
    }
  }
  has_window_ = true;
  first_ = first;
  last_ = last;

  std::optional<Error> first_error;
  for (std::size_t i = first; i <= last; ++i) {
    auto& slot = slots_[i % slots_.size()];
    if (slot.used) continue;  // necessarily reference i: see slots_
    std::vector<cv::Mat> images;
    if (auto loaded = reader_->loadImages(i, images); !loaded) {
      if (!first_error) first_error = loaded.error();
      continue;
    }
    ++load_count_;
    slot.images = std::move(images);
    slot.index = i;
    slot.used = true;
    peak_resident_bytes_ = std::max(peak_resident_bytes_, residentBytes());
  }
  if (first_error) return *first_error;
  return {};
}

Expected<void> ReferenceWindowCache::centreOn(std::size_t index, std::size_t half_width) {
  if (index >= reader_->count()) {
    return makeError("route file " + reader_->path().string() + ": reference " + std::to_string(index) +
                     " is outside the route's " + std::to_string(reader_->count()) + " references");
  }
  const std::size_t first = index > half_width ? index - half_width : 0;
  const std::size_t last = std::min(index + half_width, reader_->count() - 1);
  return setWindow(first, last);
}

const std::vector<cv::Mat>* ReferenceWindowCache::find(std::size_t index) const {
  if (!has_window_ || index < first_ || index > last_) return nullptr;
  const auto& slot = slots_[index % slots_.size()];
  return slot.used && slot.index == index ? &slot.images : nullptr;
}

std::size_t ReferenceWindowCache::residentCount() const {
  return static_cast<std::size_t>(
      std::count_if(slots_.begin(), slots_.end(), [](const Slot& s) { return s.used; }));
}

std::size_t ReferenceWindowCache::residentBytes() const {
  std::size_t n = 0;
  for (const auto& slot : slots_) {
    for (const auto& m : slot.images) n += m.total() * m.elemSize();
  }
  return n;
}

}  // namespace vigil::app
