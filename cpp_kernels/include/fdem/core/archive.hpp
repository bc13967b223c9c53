// fdem::core::Archive — the binary image of a run's state, for checkpoints that restart
// bitwise identically (docs/triaxial.md, "Checkpoints"). Every class with state appends its
// members in a fixed order (save) and reads them back in the same order (load); sections are
// tagged, so a checkpoint of another model or version fails with a message instead of loading
// garbage. Only trivially copyable values and vectors of them; native byte order.
#pragma once
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace fdem::core {

class Archive {
 public:
  std::vector<std::uint8_t> bytes;
  std::size_t pos = 0;

  Archive() = default;
  explicit Archive(std::vector<std::uint8_t> b) : bytes(std::move(b)) {}

  template <class T>
  void put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>, "Archive: only trivially copyable values");
    const auto* p = reinterpret_cast<const std::uint8_t*>(&v);
    bytes.insert(bytes.end(), p, p + sizeof(T));
  }
  template <class T>
  void put(const std::vector<T>& v) {
    static_assert(std::is_trivially_copyable_v<T>, "Archive: only vectors of trivially copyable values");
    put(static_cast<std::uint64_t>(v.size()));
    const auto* p = reinterpret_cast<const std::uint8_t*>(v.data());
    bytes.insert(bytes.end(), p, p + sizeof(T) * v.size());
  }
  void put(const std::vector<bool>&) = delete;

  template <class T>
  void get(T& v) {
    static_assert(std::is_trivially_copyable_v<T>, "Archive: only trivially copyable values");
    need(sizeof(T));
    std::memcpy(&v, bytes.data() + pos, sizeof(T));
    pos += sizeof(T);
  }
  template <class T>
  void get(std::vector<T>& v) {
    std::uint64_t n = 0;
    get(n);
    need(n * sizeof(T));
    v.resize(static_cast<std::size_t>(n));
    std::memcpy(v.data(), bytes.data() + pos, n * sizeof(T));
    pos += n * sizeof(T);
  }

  /// A section tag with a size check: `size` is a count the loading side must match (nodes,
  /// elements, ...), so a checkpoint of another model is refused.
  void tag(const char* name, std::int64_t size) {
    put(static_cast<std::uint64_t>(std::strlen(name)));
    bytes.insert(bytes.end(), name, name + std::strlen(name));
    put(size);
  }
  void expect(const char* name, std::int64_t size) {
    std::uint64_t n = 0;
    get(n);
    need(n);
    const std::string got(reinterpret_cast<const char*>(bytes.data() + pos), n);
    pos += n;
    std::int64_t s = 0;
    get(s);
    if (got != name) throw std::invalid_argument("checkpoint: expected the section '" + std::string(name) + "', found '" + got + "'");
    if (s != size)
      throw std::invalid_argument("checkpoint: section '" + got + "' was written for size " + std::to_string(s) + ", this model has " + std::to_string(size));
  }
  bool done() const { return pos == bytes.size(); }

  // Fixed-size Eigen vectors (not trivially copyable as a type): their coefficients.
  template <class V>
  void put_vec(const V& v) {
    for (int i = 0; i < v.size(); ++i) put(static_cast<double>(v[i]));
  }
  template <class V>
  void get_vec(V& v) {
    for (int i = 0; i < v.size(); ++i) get(v[i]);
  }

 private:
  void need(std::size_t n) const {
    if (pos + n > bytes.size()) throw std::invalid_argument("checkpoint: the state is truncated (corrupted file?)");
  }
};

}  // namespace fdem::core
