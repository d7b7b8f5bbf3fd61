#include "predictor/torch_archive.h"

#include <zip.h>

#include <cstdint>
#include <fstream>
#include <functional>
#include <iterator>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/testing/temp_dir.h"

namespace dcm::predictor {
namespace {

using ::testing::HasSubstr;

// Pickle bytes, written opcode by opcode.
class Pickle {
 public:
  Pickle() { Op(0x80).Byte(2); }
  Pickle& Op(uint8_t op) { return Byte(op); }
  Pickle& Byte(uint8_t b) {
    bytes_.push_back(static_cast<char>(b));
    return *this;
  }
  Pickle& U32(uint32_t v) {
    for (int i = 0; i < 4; ++i) Byte(static_cast<uint8_t>(v >> (8 * i)));
    return *this;
  }
  Pickle& Str(const std::string& s) {
    Op('X').U32(static_cast<uint32_t>(s.size()));
    bytes_ += s;
    return *this;
  }
  Pickle& Int(uint8_t v) { return Op('K').Byte(v); }
  Pickle& Global(const std::string& module, const std::string& name) {
    Op('c');
    bytes_ += module + "\n" + name + "\n";
    return *this;
  }
  // ('storage', torch.FloatStorage, key, 'cpu', numel) as a persistent id.
  Pickle& Storage(const std::string& key, uint8_t numel) {
    Op('(').Str("storage").Global("torch", "FloatStorage").Str(key).Str("cpu");
    return Int(numel).Op('t').Op('Q');
  }
  // _rebuild_tensor_v2 of that storage with these sizes and strides.
  Pickle& Tensor(const std::string& key, uint8_t numel, std::vector<uint8_t> sizes,
                 std::vector<uint8_t> strides) {
    Global("torch._utils", "_rebuild_tensor_v2").Op('(').Storage(key, numel).Int(0);
    Op('(');
    for (uint8_t v : sizes) Int(v);
    Op('t').Op('(');
    for (uint8_t v : strides) Int(v);
    Op('t').Op(0x89).Global("collections", "OrderedDict").Op(')').Op('R');
    return Op('t').Op('R');
  }
  // A module object whose state is {name: tensor} as OutputArchive writes.
  Pickle& ModuleOf(const std::function<void(Pickle&)>& attributes) {
    Global("__torch__", "Module").Op('q').Byte(0).Op(')').Op(0x81).Op('}').Op('(');
    attributes(*this);
    return Op('u').Op('b');
  }
  std::string Stop() const { return bytes_ + "."; }
  std::string Unfinished() const { return bytes_; }

 private:
  std::string bytes_;
};

int64_t NoRecords(absl::string_view) { return -1; }

absl::Status Check(const std::string& pickle,
                   StorageRecordSize sizes = NoRecords) {
  return CheckTorchPickle(pickle, sizes, "p");
}

TEST(CheckTorchPickleTest, AcceptsWhatLibTorchsPicklerWrites) {
  // {'a': 1, 'b': (True, None, 2.0)} and a tensor of 4 floats in record 0.
  Pickle p;
  p.Op('}').Op('(').Str("a").Int(1).Str("b").Op(0x88).Op('N');
  p.Op('G');
  for (int i = 0; i < 8; ++i) p.Byte(0);
  p.Op(0x87).Str("t").Global("torch._utils", "_rebuild_tensor_v2");
  p.Op('q').Byte(0).Op('(').Storage("0", 4).Int(0).Op(')').Op(')');
  p.Op(0x89).Global("collections", "OrderedDict").Op(')').Op('R').Op('t').Op('R');
  p.Op('u');
  const auto sizes = [](absl::string_view key) -> int64_t {
    return key == "0" ? 16 : -1;
  };
  EXPECT_TRUE(Check(p.Stop(), sizes).ok()) << Check(p.Stop(), sizes);
}

TEST(CheckTorchPickleTest, RefusesAStringLongerThanThePickle) {
  // The fuzz-found archive: LibTorch allocated and filled 4 GB.
  Pickle p;
  p.Op('X').U32(0xF0000000u);
  const absl::Status s = Check(p.Unfinished() + "abc");
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(s.message(), HasSubstr("declares 4026531840 bytes, 3 are left"));
}

TEST(CheckTorchPickleTest, RefusesAMemoIndexThatSkipsAhead) {
  // The other fuzz-found archive: LibTorch grew its memo to 1.9e9 entries.
  Pickle p;
  p.Op('N').Op('r').U32(1902471009u);
  const absl::Status s = Check(p.Stop());
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(s.message(), HasSubstr("memo index 1902471009 skips past 0"));
  Pickle dense;
  dense.Op('N').Op('q').Byte(0).Op('q').Byte(0).Op('h').Byte(0).Op(0x86);
  EXPECT_TRUE(Check(dense.Stop()).ok()) << Check(dense.Stop());
  Pickle missing;
  missing.Op('h').Byte(0);
  EXPECT_THAT(Check(missing.Stop()).message(), HasSubstr("memo index 0 of 0"));
}

TEST(CheckTorchPickleTest, RefusesOperationsOnValuesThatAreNotThere) {
  // LibTorch indexes its stack and marks unchecked in each of these.
  Pickle reduce;
  reduce.Global("collections", "OrderedDict").Op('R');
  EXPECT_THAT(Check(reduce.Stop()).message(), HasSubstr("REDUCE needs 2 values"));
  Pickle tuple;
  tuple.Op('N').Op('t');
  EXPECT_THAT(Check(tuple.Stop()).message(), HasSubstr("TUPLE without a MARK"));
  Pickle popped;  // the MARK's position is gone from the stack
  popped.Global("collections", "OrderedDict").Op(')').Op('(').Op('R').Op('t');
  EXPECT_THAT(Check(popped.Stop()).message(), HasSubstr("MARK lies above"));
  Pickle odd;
  odd.Op('}').Op('(').Str("a").Op('u');
  EXPECT_THAT(Check(odd.Stop()).message(), HasSubstr("odd number"));
  Pickle newobj;
  newobj.Op(0x81);
  EXPECT_THAT(Check(newobj.Stop()).message(), HasSubstr("NEWOBJ needs 1"));
  Pickle empty;
  EXPECT_THAT(Check(empty.Stop()).message(), HasSubstr("STOP leaves 0 values"));
  EXPECT_THAT(Check(Pickle().Op('N').Unfinished()).message(),
              HasSubstr("ends without STOP"));
}

TEST(CheckTorchPickleTest, RefusesContainersThatCouldHoldThemselves) {
  Pickle p;
  p.Op('}').Op('q').Byte(0).Op('(').Str("self").Op('h').Byte(0).Op('u');
  EXPECT_THAT(Check(p.Stop()).message(), HasSubstr("GET of a list or dict"));
}

TEST(CheckTorchPickleTest, RefusesDeepNesting) {
  Pickle p;
  p.Op('N');
  for (int i = 0; i < 65; ++i) p.Op(0x85);
  EXPECT_THAT(Check(p.Stop()).message(), HasSubstr("nest deeper than 64"));
  Pickle ok;
  ok.Op('N');
  for (int i = 0; i < 63; ++i) ok.Op(0x85);
  EXPECT_TRUE(Check(ok.Stop()).ok());
}

TEST(CheckTorchPickleTest, RefusesStoragesTheirRecordsCannotHold) {
  const auto sizes = [](absl::string_view key) -> int64_t {
    return key == "0" ? 16 : -1;
  };
  Pickle big;
  big.Storage("0", 5);
  EXPECT_THAT(Check(big.Stop(), sizes).message(),
              HasSubstr("declares 5 elements of 4 bytes, its record holds 16"));
  Pickle missing;
  missing.Storage("1", 1);
  EXPECT_THAT(Check(missing.Stop(), sizes).message(), HasSubstr("'1' has no record"));
  Pickle twice;  // LibTorch reads the record again for each reference
  twice.Storage("0", 4).Storage("0", 4).Op(0x86);
  EXPECT_THAT(Check(twice.Stop(), sizes).message(), HasSubstr("'0' named twice"));
  Pickle fits;
  fits.Storage("0", 4);
  EXPECT_TRUE(Check(fits.Stop(), sizes).ok());
}

TEST(CheckTorchPickleTest, RefusesWhatLibTorchDoesNotWrite) {
  Pickle unicode;
  unicode.Op('V');
  EXPECT_THAT(Check(unicode.Stop()).message(),
              HasSubstr("opcode 0x56 is not one LibTorch reads"));
  Pickle os;
  os.Global("os", "system");
  EXPECT_THAT(Check(os.Stop()).message(), HasSubstr("global os.system"));
  EXPECT_THAT(Check(std::string("N.")).message(), HasSubstr("does not start with PROTO"));
  EXPECT_THAT(Check(std::string("\x80\x04N.", 4)).message(),
              HasSubstr("protocol 4, LibTorch reads 2"));
}

// A zip written with libzip: (name, content, deflate?) records.
struct Record {
  std::string name;
  std::string content;
  bool deflate = false;
};

void WriteZip(const std::string& path, const std::vector<Record>& records) {
  int error = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &error);
  ASSERT_NE(z, nullptr) << error;
  for (const Record& r : records) {
    zip_source_t* src = zip_source_buffer(z, r.content.data(), r.content.size(), 0);
    ASSERT_NE(src, nullptr);
    const zip_int64_t index = zip_file_add(z, r.name.c_str(), src, 0);
    ASSERT_GE(index, 0);
    ASSERT_EQ(zip_set_file_compression(z, index, r.deflate ? ZIP_CM_DEFLATE : ZIP_CM_STORE, 0), 0);
  }
  ASSERT_EQ(zip_close(z), 0) << zip_strerror(z);
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void WriteAll(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

std::vector<Record> TensorArchive() {
  Pickle module;
  module.ModuleOf([](Pickle& p) { p.Str("w").Tensor("0", 4, {2, 2}, {2, 1}); });
  return {{"archive/data.pkl", module.Stop()},
          {"archive/data/0", std::string(16, '\x01')},
          {"archive/code/__torch__.py", std::string(2000, 'x'), true},
          {"archive/version", "3\n"}};
}

// A temporary directory and the archive path a.pt in it.
class ArchiveFileTest : public ::testing::Test {
 protected:
  testing::TempDir dir_;
  const std::string file_ = dir_.path() + "/a.pt";
};
class CheckTorchArchiveTest : public ArchiveFileTest {};
class ReadTensorArchiveTest : public ArchiveFileTest {
 protected:
  // ReadTensorArchive's message for TensorArchive() with `data` as data.pkl.
  std::string MessageWith(const Pickle& data) {
    std::vector<Record> records = TensorArchive();
    records[0].content = data.Stop();
    WriteZip(file_, records);
    return std::string(ReadTensorArchive(file_).status().message());
  }
};

TEST_F(CheckTorchArchiveTest, AcceptsAConsistentArchive) {
  WriteZip(file_, TensorArchive());
  EXPECT_TRUE(CheckTorchArchive(file_).ok()) << CheckTorchArchive(file_);
}

TEST_F(CheckTorchArchiveTest, RefusesACorruptedRecordByItsCrc) {
  WriteZip(file_, TensorArchive());
  std::string bytes = ReadAll(file_);
  const size_t at = bytes.find(std::string(16, '\x01'));
  ASSERT_NE(at, std::string::npos);
  bytes[at + 3] = '\x7f';  // LibTorch itself would load this as a weight
  WriteAll(file_, bytes);
  const absl::Status s = CheckTorchArchive(file_);
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(s.message(), HasSubstr("record archive/data/0"));
  EXPECT_THAT(s.message(), HasSubstr("CRC"));
}

TEST_F(CheckTorchArchiveTest, RefusesATruncatedOrForeignFile) {
  WriteZip(file_, TensorArchive());
  const std::string bytes = ReadAll(file_);
  WriteAll(file_, bytes.substr(0, bytes.size() - 10));
  EXPECT_EQ(CheckTorchArchive(file_).code(), absl::StatusCode::kDataLoss);
  WriteAll(file_, "not a zip at all");
  EXPECT_THAT(CheckTorchArchive(file_).message(), HasSubstr("not a LibTorch archive"));
  EXPECT_EQ(CheckTorchArchive(dir_.path() + "/missing.pt").code(),
            absl::StatusCode::kNotFound);
}

TEST_F(CheckTorchArchiveTest, RefusesABadPickleNamingItsRecord) {
  std::vector<Record> records = TensorArchive();
  Pickle big;
  big.ModuleOf([](Pickle& p) { p.Str("w").Tensor("0", 5, {5}, {1}); });  // 20 bytes of 16
  records[0].content = big.Stop();
  WriteZip(file_, records);
  const absl::Status s = CheckTorchArchive(file_);
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(s.message(), HasSubstr("record archive/data.pkl: storage '0' declares 5"));
}

TEST_F(CheckTorchArchiveTest, BoundsThePickleSize) {
  WriteZip(file_, TensorArchive());
  ArchiveLimits limits;
  limits.max_pickle_bytes = 40;
  EXPECT_THAT(CheckTorchArchive(file_, limits).message(),
              HasSubstr("archive/data.pkl is a pickle of"));
  EXPECT_TRUE(CheckTorchArchive(file_).ok());  // the default: 1 MB
}

TEST_F(CheckTorchArchiveTest, BoundsWhatADeflatedRecordMayInflateTo) {
  WriteZip(file_, TensorArchive());
  ArchiveLimits limits;
  limits.max_deflated_bytes = 1000;
  EXPECT_THAT(CheckTorchArchive(file_, limits).message(),
              HasSubstr("archive/code/__torch__.py inflates to 2000 bytes (limit 1000)"));
}

TEST_F(ReadTensorArchiveTest, ReturnsTheModulesTensorsAndTheirStorage) {
  WriteZip(file_, TensorArchive());
  const auto tensors = ReadTensorArchive(file_);
  ASSERT_TRUE(tensors.ok()) << tensors.status();
  ASSERT_EQ(tensors->size(), 1u);
  const TensorSpec& w = tensors->at("w");
  EXPECT_EQ(w.dtype, "Float");
  EXPECT_EQ(w.item_size, 4);
  EXPECT_EQ(w.offset, 0);
  EXPECT_EQ(w.sizes, (std::vector<int64_t>{2, 2}));
  EXPECT_EQ(w.strides, (std::vector<int64_t>{2, 1}));
  ASSERT_NE(w.storage, nullptr);
  EXPECT_EQ(*w.storage, std::string(16, '\x01'));
}

TEST_F(ReadTensorArchiveTest, RefusesAViewOutsideItsStorage) {
  Pickle outside;  // 3 x 2 elements of a 4-element storage
  outside.ModuleOf([](Pickle& p) { p.Str("w").Tensor("0", 4, {3, 2}, {2, 1}); });
  EXPECT_THAT(MessageWith(outside),
              HasSubstr("a tensor view outside storage '0' of 4 elements"));
  Pickle stride;  // a stride that walks past the end
  stride.ModuleOf([](Pickle& p) { p.Str("w").Tensor("0", 4, {2}, {200}); });
  EXPECT_THAT(MessageWith(stride), HasSubstr("outside storage"));
}

TEST_F(ReadTensorArchiveTest, RefusesWhatIsNotAModuleOfNamedTensors) {
  Pickle dict;
  dict.Op('}');
  EXPECT_THAT(MessageWith(dict), HasSubstr("does not hold a module with a state dict"));
  Pickle number;
  number.ModuleOf([](Pickle& p) { p.Str("w").Int(3); });
  EXPECT_THAT(MessageWith(number), HasSubstr("attribute 0 is not a named tensor"));
  std::vector<Record> records = TensorArchive();
  records.erase(records.begin());
  WriteZip(file_, records);
  EXPECT_THAT(ReadTensorArchive(file_).status().message(),
              HasSubstr("no record archive/data.pkl"));
}

}  // namespace
}  // namespace dcm::predictor
