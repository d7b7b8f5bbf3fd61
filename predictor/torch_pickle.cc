// The pickle model is written here: no Debian library reads Python pickles
// in C++, and what must be checked is LibTorch's own Unpickler's behaviour
// (which opcodes it runs, which of its operations index unchecked), so it
// models that Unpickler's stacks and memo rather than Python's, and keeps
// just enough of the values (strings, ints, tuples, dicts, storages and
// tensor views) to return a module's tensors.
#include "predictor/torch_pickle.h"

#include <algorithm>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace dcm::predictor {
namespace internal {
namespace {

using Kind = PickleKind;
using Value = PickleValue;

// Strings longer than this keep no text (each GET copies it).
constexpr uint64_t kMaxKeptText = 256;

// The opcodes LibTorch 1.13's Unpickler runs (pickler.h's PickleOpCode).
enum Op : uint8_t {
  kMark = '(',
  kStop = '.',
  kBinInt = 'J',
  kBinInt1 = 'K',
  kBinInt2 = 'M',
  kNone = 'N',
  kBinPersId = 'Q',
  kReduce = 'R',
  kBinUnicode = 'X',
  kAppends = 'e',
  kBuild = 'b',
  kGlobal = 'c',
  kDict = 'd',
  kEmptyDict = '}',
  kBinGet = 'h',
  kLongBinGet = 'j',
  kList = 'l',
  kEmptyList = ']',
  kBinPut = 'q',
  kLongBinPut = 'r',
  kTuple = 't',
  kEmptyTuple = ')',
  kSetItems = 'u',
  kBinFloat = 'G',
  kProto = 0x80,
  kNewObj = 0x81,
  kTuple1 = 0x85,
  kTuple2 = 0x86,
  kTuple3 = 0x87,
  kNewTrue = 0x88,
  kNewFalse = 0x89,
  kLong1 = 0x8a,
};

int64_t StorageItemSize(absl::string_view type) {
  static const auto* const sizes = new std::map<std::string, int64_t, std::less<>>{
      {"Float", 4}, {"Double", 8}, {"Half", 2}, {"BFloat16", 2}, {"Long", 8},
      {"Int", 4},   {"Short", 2},  {"Char", 1}, {"Byte", 1},     {"Bool", 1}};
  const auto it = sizes->find(type);
  return it == sizes->end() ? 0 : it->second;
}

// A tuple of non-negative ints as a vector, or false.
bool IntTuple(const Value& v, std::vector<int64_t>* out) {
  if (v.kind != Kind::kTuple) return false;
  out->clear();
  for (const Value& item : *v.items) {
    if (item.kind != Kind::kInt || item.number < 0) return false;
    out->push_back(item.number);
  }
  return true;
}

// Whether the strided view (offset, sizes, strides) lies inside `numel`
// elements, without overflow.
bool ViewInside(int64_t offset, const std::vector<int64_t>& sizes,
                const std::vector<int64_t>& strides, int64_t numel) {
  if (sizes.size() != strides.size() || offset < 0) return false;
  int64_t last = offset;  // the largest element index the view touches
  for (size_t d = 0; d < sizes.size(); ++d) {
    if (sizes[d] == 0) return true;  // an empty view touches nothing
    const int64_t span = sizes[d] - 1;
    if (strides[d] != 0 && span > (numel - last) / strides[d]) return false;
    last += span * strides[d];
  }
  return last < numel;
}

// Globals LibTorch's pickler writes: module classes, tensors, typed lists.
bool KnownGlobal(absl::string_view module, absl::string_view name) {
  if (module == "__torch__" || absl::StartsWith(module, "__torch__.")) return true;
  if (module == "torch._utils") return name == "_rebuild_tensor_v2";
  if (module == "collections") return name == "OrderedDict";
  if (module == "builtins") return name == "complex";
  if (module == "torch") return name == "device";
  if (module == "torch.jit._pickle") {
    return name == "build_intlist" || name == "build_tensorlist" ||
           name == "build_doublelist" || name == "build_boollist" ||
           name == "build_tensor_from_id" || name == "restore_type_tag";
  }
  return false;
}

class PickleChecker {
 public:
  PickleChecker(absl::string_view pickle, const StorageRecordSize& record_size,
                absl::string_view what, const ArchiveLimits& limits)
      : bytes_(pickle), record_size_(record_size), what_(what), limits_(limits) {}

  // Runs the pickle; the value it leaves is root().
  absl::Status Run() {
    uint8_t op = 0;
    if (!ReadByte(&op) || op != kProto) return Fail("does not start with PROTO");
    uint8_t protocol = 0;
    if (!ReadByte(&protocol) || protocol != 2)
      return Fail(absl::StrCat("protocol ", protocol, ", LibTorch reads 2"));
    while (true) {
      op_start_ = pos_;
      if (!ReadByte(&op)) return Fail("ends without STOP");
      if (op == kStop) break;
      absl::Status s = Step(op);
      if (!s.ok()) return s;
    }
    if (stack_.size() != 1 || !marks_.empty()) {
      return Fail(absl::StrCat("STOP leaves ", stack_.size(), " values and ",
                               marks_.size(), " marks"));
    }
    return absl::OkStatus();
  }
  const Value& root() const { return stack_.back(); }

 private:
  absl::Status Fail(absl::string_view why) const {
    return absl::DataLossError(
        absl::StrCat(what_, ": ", why, " at byte ", op_start_));
  }

  bool ReadByte(uint8_t* out) {
    if (pos_ >= bytes_.size()) return false;
    *out = static_cast<uint8_t>(bytes_[pos_++]);
    return true;
  }
  // Little-endian unsigned integer of `n` bytes.
  bool ReadUint(int n, uint64_t* out) {
    if (bytes_.size() - pos_ < static_cast<size_t>(n)) return false;
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; --i)
      v = (v << 8) | static_cast<uint8_t>(bytes_[pos_ + i]);
    pos_ += n;
    *out = v;
    return true;
  }
  bool ReadLine(std::string* out) {
    const size_t end = bytes_.find('\n', pos_);
    if (end == absl::string_view::npos) return false;
    *out = std::string(bytes_.substr(pos_, end - pos_));
    pos_ = end + 1;
    return true;
  }

  absl::Status Push(Value v) {
    if (v.depth > limits_.max_depth)
      return Fail(absl::StrCat("values nest deeper than ", limits_.max_depth));
    stack_.push_back(std::move(v));
    return absl::OkStatus();
  }
  absl::Status Need(size_t n, absl::string_view op) const {
    if (stack_.size() < n)
      return Fail(absl::StrCat(op, " needs ", n, " values, the stack has ",
                               stack_.size()));
    return absl::OkStatus();
  }
  // Pops the top mark; its position must still be inside the stack.
  absl::Status PopMark(absl::string_view op, size_t* start) {
    if (marks_.empty()) return Fail(absl::StrCat(op, " without a MARK"));
    *start = marks_.back();
    marks_.pop_back();
    if (*start > stack_.size())
      return Fail(absl::StrCat(op, "'s MARK lies above the stack"));
    return absl::OkStatus();
  }
  int MaxDepth(size_t from) const {
    int d = 0;
    for (size_t i = from; i < stack_.size(); ++i) d = std::max(d, stack_[i].depth);
    return d;
  }
  absl::Status MakeTuple(size_t from) {
    Value t;
    t.kind = Kind::kTuple;
    t.depth = 1 + MaxDepth(from);
    t.items = std::make_shared<std::vector<Value>>(
        stack_.begin() + static_cast<std::ptrdiff_t>(from), stack_.end());
    stack_.resize(from);
    return Push(std::move(t));
  }
  absl::Status Put(uint64_t id) {
    if (stack_.empty()) return Fail("PUT on an empty stack");
    if (id > memo_.size())
      return Fail(absl::StrCat("memo index ", id, " skips past ", memo_.size()));
    if (id == memo_.size()) {
      memo_.push_back(stack_.back());
    } else {
      memo_[id] = stack_.back();
    }
    return absl::OkStatus();
  }
  absl::Status Get(uint64_t id) {
    if (id >= memo_.size())
      return Fail(absl::StrCat("memo index ", id, " of ", memo_.size()));
    const Value& v = memo_[id];
    if (v.kind == Kind::kList || v.kind == Kind::kDict)
      return Fail("GET of a list or dict");
    return Push(v);
  }
  absl::Status Storage() {
    if (absl::Status s = Need(1, "BINPERSID"); !s.ok()) return s;
    const Value args = stack_.back();
    stack_.pop_back();
    const std::vector<Value>* a = args.kind == Kind::kTuple ? args.items.get() : nullptr;
    if (a == nullptr || a->size() != 5 || (*a)[0].kind != Kind::kString ||
        (*a)[0].text != "storage" || (*a)[1].kind != Kind::kStorageType ||
        (*a)[2].kind != Kind::kString || (*a)[3].kind != Kind::kString ||
        (*a)[4].kind != Kind::kInt) {
      return Fail("BINPERSID is not ('storage', type, key, location, numel)");
    }
    const Value& type = (*a)[1];
    const std::string& key = (*a)[2].text;
    const int64_t numel = (*a)[4].number;
    if (key.empty()) return Fail("a storage without a key");
    if (!storage_keys_.insert(key).second)
      return Fail(absl::StrCat("storage '", key, "' named twice"));
    if (numel < 0) return Fail(absl::StrCat("storage '", key, "' has numel ", numel));
    if (numel > 0) {
      const int64_t size = record_size_(key);
      if (size < 0) return Fail(absl::StrCat("storage '", key, "' has no record"));
      if (numel > size / type.number) {
        return Fail(absl::StrCat("storage '", key, "' declares ", numel,
                                 " elements of ", type.number,
                                 " bytes, its record holds ", size, " bytes"));
      }
    }
    Value v;
    v.kind = Kind::kStorage;
    v.number = numel;
    v.text = key;
    auto spec = std::make_shared<TensorSpec>();
    spec->dtype = type.text;
    spec->item_size = type.number;
    v.tensor = std::move(spec);
    return Push(std::move(v));
  }
  absl::Status Global() {
    std::string module, name;
    if (!ReadLine(&module) || !ReadLine(&name)) return Fail("GLOBAL runs past the end");
    Value v;
    if (module == "torch" && absl::EndsWith(name, "Storage")) {
      v.kind = Kind::kStorageType;
      v.text = name.substr(0, name.size() - 7);
      v.number = StorageItemSize(v.text);
      if (v.number == 0) return Fail(absl::StrCat("unknown storage torch.", name));
      return Push(std::move(v));
    }
    if (!KnownGlobal(module, name))
      return Fail(absl::StrCat("global ", module, ".", name, " is not LibTorch's"));
    v.kind = Kind::kGlobal;
    v.text = absl::StrCat(module, " ", name);
    return Push(std::move(v));
  }
  // _rebuild_tensor_v2(storage, offset, sizes, strides, requires_grad,
  // hooks): a view that must lie inside the storage.
  absl::Status Tensor(const Value& args, Value* out) {
    const std::vector<Value>* a = args.kind == Kind::kTuple ? args.items.get() : nullptr;
    auto spec = std::make_shared<TensorSpec>();
    if (a == nullptr || a->size() != 6 || (*a)[0].kind != Kind::kStorage ||
        (*a)[1].kind != Kind::kInt || !IntTuple((*a)[2], &spec->sizes) ||
        !IntTuple((*a)[3], &spec->strides) || (*a)[4].kind != Kind::kBool) {
      return Fail("_rebuild_tensor_v2 without (storage, offset, sizes, strides, bool, hooks)");
    }
    const Value& storage = (*a)[0];
    if (!ViewInside((*a)[1].number, spec->sizes, spec->strides, storage.number)) {
      return Fail(absl::StrCat("a tensor view outside storage '", storage.text,
                               "' of ", storage.number, " elements"));
    }
    spec->dtype = storage.tensor->dtype;
    spec->item_size = storage.tensor->item_size;
    spec->offset = (*a)[1].number;
    out->kind = Kind::kTensor;
    out->text = storage.text;  // the record key, resolved by ReadTensorArchive
    out->number = storage.number;
    out->tensor = std::move(spec);
    return absl::OkStatus();
  }
  // REDUCE and BUILD: a global applied to the value above it.
  absl::Status Apply(absl::string_view op) {
    if (absl::Status s = Need(2, op); !s.ok()) return s;
    const Value& global = stack_[stack_.size() - 2];
    if (global.kind != Kind::kGlobal)
      return Fail(absl::StrCat(op, " of a value that is not a global"));
    const Value& arg = stack_.back();
    Value v;
    v.depth = 1 + arg.depth;
    if (global.text == "torch._utils _rebuild_tensor_v2") {
      if (absl::Status s = Tensor(arg, &v); !s.ok()) return s;
    } else {
      v.kind = Kind::kObject;
      v.text = global.text;
      if (arg.kind == Kind::kDict) v.items = arg.items;
    }
    stack_.resize(stack_.size() - 2);
    return Push(std::move(v));
  }
  // SETITEMS (pairs into a dict) and APPENDS (items into a list) below the
  // mark; DICT and LIST make a new one from the items.
  absl::Status Fill(uint8_t op) {
    const char* name = op == kSetItems ? "SETITEMS" : op == kAppends ? "APPENDS"
                       : op == kDict   ? "DICT" : "LIST";
    size_t start = 0;
    absl::Status s = PopMark(name, &start);
    if (!s.ok()) return s;
    const bool pairs = op == kSetItems || op == kDict;
    if (pairs && (stack_.size() - start) % 2 != 0)
      return Fail(absl::StrCat(name, " of an odd number of values"));
    const int depth = 1 + MaxDepth(start);
    if (op == kSetItems || op == kAppends) {
      const Kind want = op == kSetItems ? Kind::kDict : Kind::kList;
      if (start == 0 || stack_[start - 1].kind != want)
        return Fail(absl::StrCat(name, " into a value that is not a ",
                                 op == kSetItems ? "dict" : "list"));
      Value& target = stack_[start - 1];
      target.depth = std::max(target.depth, depth);
      if (target.depth > limits_.max_depth)
        return Fail(absl::StrCat("values nest deeper than ", limits_.max_depth));
      if (op == kSetItems) {
        target.items->insert(target.items->end(),
                             stack_.begin() + static_cast<std::ptrdiff_t>(start),
                             stack_.end());
      }
      stack_.resize(start);
      return absl::OkStatus();
    }
    Value v;
    v.kind = op == kDict ? Kind::kDict : Kind::kList;
    v.depth = depth;
    if (op == kDict) {
      v.items = std::make_shared<std::vector<Value>>(
          stack_.begin() + static_cast<std::ptrdiff_t>(start), stack_.end());
    }
    stack_.resize(start);
    return Push(std::move(v));
  }

  absl::Status Step(uint8_t op);

  absl::string_view bytes_;
  const StorageRecordSize& record_size_;
  std::string what_;  // owned: callers pass temporaries
  const ArchiveLimits& limits_;
  size_t pos_ = 0;
  size_t op_start_ = 0;
  std::vector<Value> stack_;
  std::vector<size_t> marks_;
  std::vector<Value> memo_;
  std::set<std::string> storage_keys_;
};

absl::Status PickleChecker::Step(uint8_t op) {
  uint64_t n = 0;
  Value v;
  switch (op) {
    case kMark:
      marks_.push_back(stack_.size());
      return absl::OkStatus();
    case kBinInt1:
    case kBinInt2:
    case kBinInt: {
      const int width = op == kBinInt1 ? 1 : op == kBinInt2 ? 2 : 4;
      if (!ReadUint(width, &n)) return Fail("integer runs past the end");
      v.kind = Kind::kInt;
      v.number = width == 4 ? static_cast<int32_t>(n) : static_cast<int64_t>(n);
      return Push(std::move(v));
    }
    case kLong1: {
      if (!ReadUint(1, &n) || n != 8) return Fail("LONG1 is not 8 bytes");
      if (!ReadUint(8, &n)) return Fail("LONG1 runs past the end");
      v.kind = Kind::kInt;
      v.number = static_cast<int64_t>(n);
      return Push(std::move(v));
    }
    case kBinFloat:
      if (!ReadUint(8, &n)) return Fail("BINFLOAT runs past the end");
      v.kind = Kind::kFloat;
      return Push(std::move(v));
    case kNewTrue:
    case kNewFalse:
      v.kind = Kind::kBool;
      return Push(std::move(v));
    case kNone:
      return Push(std::move(v));
    case kBinUnicode: {
      if (!ReadUint(4, &n)) return Fail("BINUNICODE length runs past the end");
      if (n > bytes_.size() - pos_) {
        return Fail(absl::StrCat("BINUNICODE declares ", n, " bytes, ",
                                 bytes_.size() - pos_, " are left"));
      }
      v.kind = Kind::kString;
      // Keys, locations and names are short; a long string's text is not
      // needed by any check.
      if (n <= kMaxKeptText) v.text = std::string(bytes_.substr(pos_, n));
      pos_ += n;
      return Push(std::move(v));
    }
    case kEmptyTuple:
      v.kind = Kind::kTuple;
      v.depth = 1;
      v.items = std::make_shared<std::vector<Value>>();
      return Push(std::move(v));
    case kTuple1:
    case kTuple2:
    case kTuple3: {
      const size_t count = op - kTuple1 + 1;
      if (absl::Status s = Need(count, "TUPLEn"); !s.ok()) return s;
      return MakeTuple(stack_.size() - count);
    }
    case kTuple: {
      size_t start = 0;
      absl::Status s = PopMark("TUPLE", &start);
      if (!s.ok()) return s;
      return MakeTuple(start);
    }
    case kEmptyList:
    case kEmptyDict:
      v.kind = op == kEmptyList ? Kind::kList : Kind::kDict;
      v.depth = 1;
      if (op == kEmptyDict) v.items = std::make_shared<std::vector<Value>>();
      return Push(std::move(v));
    case kAppends:
    case kSetItems:
    case kList:
    case kDict:
      return Fill(op);
    case kBinPut:
    case kLongBinPut:
      if (!ReadUint(op == kBinPut ? 1 : 4, &n)) return Fail("PUT runs past the end");
      return Put(n);
    case kBinGet:
    case kLongBinGet:
      if (!ReadUint(op == kBinGet ? 1 : 4, &n)) return Fail("GET runs past the end");
      return Get(n);
    case kGlobal:
      return Global();
    case kNewObj:
      if (absl::Status s = Need(1, "NEWOBJ"); !s.ok()) return s;
      if (stack_.back().kind != Kind::kTuple) return Fail("NEWOBJ of a non-tuple");
      stack_.pop_back();
      return absl::OkStatus();
    case kReduce:
      return Apply("REDUCE");
    case kBuild:
      return Apply("BUILD");
    case kBinPersId:
      return Storage();
    default:
      return Fail(absl::StrFormat("opcode 0x%02x is not one LibTorch reads", op));
  }
}

}  // namespace

absl::Status RunTorchPickle(absl::string_view pickle,
                            const StorageRecordSize& record_size,
                            absl::string_view what, const ArchiveLimits& limits,
                            PickleValue* root) {
  PickleChecker checker(pickle, record_size, what, limits);
  absl::Status s = checker.Run();
  if (s.ok() && root != nullptr) *root = checker.root();
  return s;
}

}  // namespace internal

absl::Status CheckTorchPickle(absl::string_view pickle,
                              const StorageRecordSize& record_size,
                              absl::string_view what,
                              const ArchiveLimits& limits) {
  return internal::RunTorchPickle(pickle, record_size, what, limits, nullptr);
}

}  // namespace dcm::predictor
