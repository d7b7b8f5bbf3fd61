// SceneAdminService.UploadScene through the real handlers of an in-process
// dcm-server (fuzz_server.h) on loopback gRPC: the chunk stream reader, the
// header and payload checks, the image header reader, decoding, the map
// encode and the store commit. The stream is built from the bytes: a
// header (scene name, homography of 0-12 values, scale, declared sizes,
// label format), an image that is either a PNG made here at a size the
// bytes choose (so uploads get past decoding often) with some bytes
// overwritten, or raw bytes; labels as a PNG mask, polygon JSON or raw
// bytes; payloads cut into chunks at chosen points, sometimes out of order,
// with a second header or none. Properties: every upload gets a code that
// CheckAnswer accepts, with a message; an OK answer names the scene and a map
// version that ListVersions then reports. Old versions are removed every
// 64 accepted uploads (the store lives in /dev/shm).
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "fuzz/byte_reader.h"
#include "fuzz/fuzz_server.h"
#include "fuzz/fuzz_util.h"
#include "store/store.h"

namespace {

std::string Png(int height, int width, int channels, uint8_t seed) {
  cv::Mat image(height, width, channels == 1 ? CV_8UC1 : CV_8UC3);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width * channels; ++c) {
      image.ptr<uint8_t>(r)[c] = static_cast<uint8_t>(seed + r * 7 + c * 3);
    }
  }
  std::vector<uint8_t> bytes;
  cv::imencode(".png", image, bytes);
  return std::string(bytes.begin(), bytes.end());
}

std::string Image(dcm::fuzz::ByteReader& in) {
  if (in.InRange<int>(0, 3) == 0) return in.String(4096);
  const int height = in.InRange<int>(16, 160);
  const int width = in.InRange<int>(16, 160);
  std::string png = Png(height, width, in.Bool() ? 3 : 1, in.Integral<uint8_t>());
  const int edits = in.InRange<int>(0, 3);
  for (int i = 0; i < edits && !png.empty(); ++i) {
    png[in.InRange<size_t>(0, png.size() - 1)] = in.Integral<char>();
  }
  if (in.InRange<int>(0, 7) == 0) {
    png.resize(in.InRange<size_t>(0, png.size()));
  }
  return png;
}

void AddChunks(dcm::fuzz::ByteReader& in, const std::string& payload, bool labels,
               std::vector<dcm::v1::UploadSceneChunk>* chunks) {
  size_t at = 0;
  while (at < payload.size()) {
    const size_t n = in.InRange<size_t>(1, payload.size() - at);
    dcm::v1::UploadSceneChunk chunk;
    if (labels) {
      chunk.set_labels(payload.substr(at, n));
    } else {
      chunk.set_image(payload.substr(at, n));
    }
    chunks->push_back(std::move(chunk));
    at += n;
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  dcm::fuzz::FuzzServer& server = dcm::fuzz::GetFuzzServer();
  dcm::fuzz::ByteReader in(data, size);
  dcm::v1::SceneHeader header;
  static const char* const kNames[] = {"up0", "up1", "alpha", "beta"};
  header.set_scene(in.Bool() ? kNames[in.InRange<int>(0, 3)]
                                    : in.String(70));
  if (in.Bool()) {
    const int n = in.Bool() ? 9 : in.InRange<int>(0, 12);
    const double diagonal = in.DoubleInRange(0.01, 0.2);
    for (int i = 0; i < n; ++i) {
      double v = (i == 0 || i == 4) ? diagonal : (i == 8 ? 1.0 : 0.0);
      if (in.InRange<int>(0, 7) == 0) v = in.AnyDouble();
      header.add_world_from_pixel(v);
    }
  }
  if (in.Bool()) {
    header.set_scale(in.Bool() ? in.DoubleInRange(1, 40)
                                      : in.AnyDouble());
  }
  const std::string image = Image(in);
  std::string labels;
  const int format = in.InRange<int>(-1, 3);
  header.set_label_format(static_cast<dcm::v1::SceneHeader::LabelFormat>(format));
  if (format == 1) {
    labels = in.Bool() ? Png(in.InRange<int>(16, 160),
                                    in.InRange<int>(16, 160), 1, 1)
                              : in.String(2048);
  } else if (format != 0 || in.InRange<int>(0, 7) == 0) {
    labels = in.String(4096);
  }
  header.set_image_bytes(in.InRange<int>(0, 7) == 0 ? in.Integral<int64_t>()
                                                                   : static_cast<int64_t>(image.size()));
  header.set_labels_bytes(in.InRange<int>(0, 7) == 0 ? in.Integral<int64_t>()
                                                                    : static_cast<int64_t>(labels.size()));

  if (!dcm::fuzz::ReachesHandlers(header)) return 0;
  std::vector<dcm::v1::UploadSceneChunk> chunks;
  const int order = in.InRange<int>(0, 15);
  dcm::v1::UploadSceneChunk first;
  *first.mutable_header() = header;
  if (order != 0) chunks.push_back(first);  // 0: no header
  if (order == 1) {
    AddChunks(in, labels, true, &chunks);
    AddChunks(in, image, false, &chunks);
  } else {
    AddChunks(in, image, false, &chunks);
    if (order == 2) chunks.push_back(first);  // a second header
    AddChunks(in, labels, true, &chunks);
  }

  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  dcm::v1::UploadSceneResponse response;
  auto writer = server.admin->UploadScene(&context, &response);
  for (const auto& chunk : chunks) {
    if (!writer->Write(chunk)) break;  // the server ended the call early
  }
  writer->WritesDone();
  const grpc::Status status = writer->Finish();
  if (!dcm::fuzz::CheckAnswer("UploadScene", status, header)) return 0;
  DCM_FUZZ_CHECK(response.scene() == header.scene());
  DCM_FUZZ_CHECK(response.map_version() > 0);
  {
    grpc::ClientContext list_context;
    dcm::v1::ListVersionsRequest list;
    list.set_scene(header.scene());
    dcm::v1::ListVersionsResponse versions;
    const grpc::Status listed = server.admin->ListVersions(&list_context, list, &versions);
    DCM_FUZZ_CHECK(listed.ok());
    bool found = false;
    for (const auto& v : versions.map_versions()) found |= v.version() == response.map_version();
    DCM_FUZZ_CHECK(found);
  }
  static int accepted = 0;
  if (++accepted % 64 == 0) {
    auto store = dcm::store::CheckpointStore::Create({.root = server.store_root + "/store"});
    DCM_FUZZ_CHECK(store.ok());
    for (const char* scene : kNames) {
      const auto versions = (*store)->ListVersions(dcm::store::Kind::kMap, scene);
      if (!versions.ok() || versions->size() < 2) continue;
      for (size_t i = 0; i + 1 < versions->size(); ++i) {
        (void)(*store)->RemoveVersion(dcm::store::Kind::kMap, scene, (*versions)[i]);
      }
    }
  }
  return 0;
}
