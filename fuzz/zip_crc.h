// The fuzz input with the CRC-32 of every stored zip record recomputed, so
// that archive_fuzzer's mutations of records get past the CRC check in
// predictor/torch_archive.cc and reach its pickle check and LibTorch's
// reader. Written here because it must accept what a zip library refuses
// (inconsistent, truncated or overlapping records): it walks the central
// directory, and skips any entry whose fields point outside the input.
#ifndef DCM_FUZZ_ZIP_CRC_H_
#define DCM_FUZZ_ZIP_CRC_H_

#include <zlib.h>

#include <cstdint>
#include <string>

namespace dcm::fuzz {

inline uint32_t Le(const std::string& b, size_t at, int n) {
  uint32_t v = 0;
  for (int i = n - 1; i >= 0; --i) v = (v << 8) | static_cast<uint8_t>(b[at + i]);
  return v;
}

inline void PutLe32(std::string& b, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) b[at + i] = static_cast<char>(v >> (8 * i));
}

inline std::string WithStoredCrcsFixed(std::string b) {
  // The end-of-central-directory record: the last "PK\5\6" with room for
  // its 22 bytes.
  if (b.size() < 22) return b;
  size_t eocd = std::string::npos;
  for (size_t i = b.size() - 22 + 1; i-- > 0;) {
    if (Le(b, i, 4) == 0x06054b50) {
      eocd = i;
      break;
    }
  }
  if (eocd == std::string::npos) return b;
  const uint32_t entries = Le(b, eocd + 10, 2);
  size_t at = Le(b, eocd + 16, 4);
  for (uint32_t e = 0; e < entries; ++e) {
    if (at > b.size() || b.size() - at < 46 || Le(b, at, 4) != 0x02014b50) break;
    const uint32_t method = Le(b, at + 10, 2);
    const uint32_t size = Le(b, at + 20, 4);
    const size_t local = Le(b, at + 42, 4);
    const size_t next = at + 46 + Le(b, at + 28, 2) + Le(b, at + 30, 2) + Le(b, at + 32, 2);
    if (method == 0 && local <= b.size() && b.size() - local >= 30 &&
        Le(b, local, 4) == 0x04034b50) {
      const size_t data = local + 30 + Le(b, local + 26, 2) + Le(b, local + 28, 2);
      if (data <= b.size() && b.size() - data >= size) {
        const uint32_t crc = static_cast<uint32_t>(crc32(
            0L, reinterpret_cast<const Bytef*>(b.data() + data), size));
        PutLe32(b, at + 16, crc);
        if ((Le(b, local + 6, 2) & 0x8) == 0) {
          PutLe32(b, local + 14, crc);
        } else if (b.size() - data - size >= 8) {
          // The CRC is in the data descriptor after the data (LibTorch's
          // writer sets flag bit 3), after an optional signature.
          const size_t d = data + size;
          PutLe32(b, Le(b, d, 4) == 0x08074b50 ? d + 4 : d, crc);
        }
      }
    }
    at = next;
  }
  return b;
}

}  // namespace dcm::fuzz

#endif  // DCM_FUZZ_ZIP_CRC_H_
