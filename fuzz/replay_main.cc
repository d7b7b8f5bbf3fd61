// The fuzz targets without libFuzzer, for the normal (g++) build's tests:
//
//   <target>_replay [--mutate-seconds S] [--seed N] FILE_OR_DIR...
//
// runs LLVMFuzzerTestOneInput on every file given (directories: every file
// in them, sorted), which replays the committed seeds and the regression
// inputs of past findings, then, for S seconds, on blind mutations of them
// (bit flips, byte overwrites, erased, inserted and duplicated ranges,
// truncations, splices of two inputs; seeded, so a run repeats). This is no
// substitute for coverage-guided fuzzing (scripts/fuzz, clang): it keeps
// every target building and its seeds passing in CI, and shakes the parsers
// a little. A finding aborts, as under libFuzzer; the input is written to
// ./replay-crash-<target> first (its name is printed).
#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);
extern "C" __attribute__((weak)) int LLVMFuzzerInitialize(int* argc, char*** argv);

namespace {

namespace fs = std::filesystem;

std::string g_target;
const std::vector<uint8_t>* g_current = nullptr;

void SaveCurrent() {
  if (g_current == nullptr) return;
  const std::string path = "replay-crash-" + g_target;
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(g_current->data()),
            static_cast<std::streamsize>(g_current->size()));
  std::fprintf(stderr, "replay: the input is in %s (%zu bytes)\n", path.c_str(),
               g_current->size());
}

void Run(const std::vector<uint8_t>& input) {
  g_current = &input;
  LLVMFuzzerTestOneInput(input.data(), input.size());
  g_current = nullptr;
}

std::vector<uint8_t> Read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

std::vector<uint8_t> Mutate(const std::vector<std::vector<uint8_t>>& pool, std::mt19937_64& rng) {
  std::vector<uint8_t> v = pool[rng() % pool.size()];
  const int edits = 1 + static_cast<int>(rng() % 4);
  for (int e = 0; e < edits; ++e) {
    const size_t n = v.size();
    switch (rng() % 7) {
      case 0:  // flip a bit
        if (n > 0) v[rng() % n] ^= static_cast<uint8_t>(1u << (rng() % 8));
        break;
      case 1:  // overwrite a byte, often with an interesting one
        if (n > 0) {
          static const uint8_t kBytes[] = {0, 0xff, 0x7f, 0x80, '\n', ' ', '-', '9', '"', '{'};
          v[rng() % n] = rng() % 2 ? kBytes[rng() % sizeof kBytes] : static_cast<uint8_t>(rng());
        }
        break;
      case 2: {  // erase a range
        if (n == 0) break;
        const size_t at = rng() % n;
        v.erase(v.begin() + at, v.begin() + std::min(n, at + 1 + rng() % 16));
        break;
      }
      case 3: {  // insert random bytes
        const size_t at = n == 0 ? 0 : rng() % (n + 1);
        std::vector<uint8_t> bytes(1 + rng() % 16);
        for (auto& b : bytes) b = static_cast<uint8_t>(rng());
        v.insert(v.begin() + at, bytes.begin(), bytes.end());
        break;
      }
      case 4: {  // duplicate a range
        if (n == 0) break;
        const size_t at = rng() % n;
        const size_t len = std::min(n - at, 1 + rng() % 64);
        std::vector<uint8_t> range(v.begin() + at, v.begin() + at + len);
        v.insert(v.begin() + rng() % (v.size() + 1), range.begin(), range.end());
        break;
      }
      case 5:  // truncate
        if (n > 0) v.resize(rng() % n);
        break;
      default: {  // splice with another input
        const auto& other = pool[rng() % pool.size()];
        if (other.empty() || n == 0) break;
        v.resize(rng() % n);
        const size_t from = rng() % other.size();
        v.insert(v.end(), other.begin() + from, other.end());
      }
    }
  }
  if (v.size() > (1u << 20)) v.resize(1u << 20);
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  g_target = fs::path(argv[0]).filename().string();
  if (LLVMFuzzerInitialize != nullptr) LLVMFuzzerInitialize(&argc, &argv);
  double seconds = 0;
  uint64_t seed = 1;
  std::vector<fs::path> files;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--mutate-seconds" && i + 1 < argc) {
      seconds = std::atof(argv[++i]);
    } else if (a == "--seed" && i + 1 < argc) {
      seed = std::strtoull(argv[++i], nullptr, 10);
    } else if (fs::is_directory(a)) {
      std::vector<fs::path> in;
      for (const auto& e : fs::directory_iterator(a))
        if (e.is_regular_file()) in.push_back(e.path());
      std::sort(in.begin(), in.end());
      files.insert(files.end(), in.begin(), in.end());
    } else if (fs::is_regular_file(a)) {
      files.push_back(a);
    } else {
      std::fprintf(stderr, "%s: no such file or directory: %s\n", g_target.c_str(), a.c_str());
      return 2;
    }
  }
  // A finding (abort, or a crash) saves the input first. Not
  // async-signal-safe, which is acceptable in a test driver that dies next.
  for (int sig : {SIGABRT, SIGSEGV, SIGBUS, SIGFPE}) {
    std::signal(sig, [](int s) {
      SaveCurrent();
      std::signal(s, SIG_DFL);
      std::raise(s);
    });
  }
  std::vector<std::vector<uint8_t>> pool;
  for (const auto& f : files) {
    pool.push_back(Read(f));
    Run(pool.back());
  }
  if (pool.empty()) pool.emplace_back();
  size_t mutations = 0;
  std::mt19937_64 rng(seed);
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (seconds > 0 && std::chrono::steady_clock::now() < end) {
    Run(Mutate(pool, rng));
    ++mutations;
  }
  std::printf("%s: %zu inputs replayed, %zu mutations in %.1f s (seed %llu), no finding\n",
              g_target.c_str(), files.size(), mutations, seconds,
              static_cast<unsigned long long>(seed));
  return 0;
}
