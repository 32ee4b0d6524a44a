// Benchmark, not a test: how much of a second core this machine gives, by kind of work. Each
// kernel runs pinned on CPU 0 alone, on CPU 1 alone, then on both at once (each thread the same
// work); the ratio alone / together is the ceiling of the report's efficiency (eq. 4.1, np 1 to
// np 2) for a program made only of that kind of work. The partitioner is mostly the last three
// kinds; Embree traversal of a large BVH is mostly the second.
//
//   core_scaling [repeat=5] [MiB=256]
//
// Kernels: compute (a register-only integer recurrence), gather (dependent-free random reads
// over MiB of huge-page memory, like a radix pass or a record gather), copy (memcpy of MiB/2
// between two warm buffers), first touch (map MiB of fresh anonymous memory, write it, unmap).
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <thread>
#include <vector>

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

void Pin(int cpu) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  pthread_setaffinity_np(pthread_self(), sizeof(set), &set);
}

uint64_t* MapHuge(size_t bytes) {
  void* p = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (p == MAP_FAILED) {
    std::perror("mmap");
    std::exit(1);
  }
  madvise(p, bytes, MADV_HUGEPAGE);
  return static_cast<uint64_t*>(p);
}

// One thread's buffers, made (and first touched) before any timing.
struct Work {
  size_t bytes = 0;
  uint64_t* table = nullptr;  // gather: random indices into itself
  char* from = nullptr;       // copy
  char* to = nullptr;
  volatile uint64_t sink = 0;

  explicit Work(size_t b) : bytes(b) {
    const size_t n = bytes / 8;
    table = MapHuge(bytes);
    uint64_t x = 88172645463325252ull;
    for (size_t i = 0; i < n; ++i) {
      x ^= x << 13;
      x ^= x >> 7;
      x ^= x << 17;
      table[i] = x % n;
    }
    from = reinterpret_cast<char*>(MapHuge(bytes / 2));
    to = reinterpret_cast<char*>(MapHuge(bytes / 2));
    std::memset(from, 1, bytes / 2);
    std::memset(to, 2, bytes / 2);
  }
  ~Work() {
    munmap(table, bytes);
    munmap(from, bytes / 2);
    munmap(to, bytes / 2);
  }

  void Compute() {
    uint64_t x = 1;
    for (long i = 0; i < 200000000; ++i) {
      x = x * 6364136223846793005ull + 1442695040888963407ull;
      x ^= x >> 13;
    }
    sink = x;
  }
  void Gather() {
    const size_t n = bytes / 8;
    uint64_t s = 0;
    for (size_t i = 0; i < n; ++i) s += table[table[i]];
    sink = s;
  }
  void Copy() {
    for (int r = 0; r < 8; ++r) std::memcpy(to, from, bytes / 2);
    sink = static_cast<uint64_t>(to[bytes / 4]);
  }
  void FirstTouch() {
    char* p = reinterpret_cast<char*>(MapHuge(bytes));
    std::memset(p, 3, bytes);
    sink = static_cast<uint64_t>(p[bytes / 3]);
    munmap(p, bytes);
  }
};

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  const int repeat = argc > 1 ? std::max(1, std::atoi(argv[1])) : 5;
  const size_t mib = argc > 2 ? static_cast<size_t>(std::max(8, std::atoi(argv[2]))) : 256;
  const unsigned cpus = std::thread::hardware_concurrency();
  if (cpus < 2) {
    std::printf("one CPU: nothing to compare\n");
    return 0;
  }
  struct Kernel {
    const char* name;
    void (Work::*run)();
  };
  const Kernel kernels[] = {{"compute", &Work::Compute},
                            {"gather", &Work::Gather},
                            {"copy", &Work::Copy},
                            {"first touch", &Work::FirstTouch}};
  std::printf("%u CPUs; %zu MiB per thread; medians of %d\n", cpus, mib, repeat);
  std::printf("%-12s %10s %10s %16s %10s\n", "kernel", "cpu0 s", "cpu1 s", "both s (0, 1)",
              "ceiling");
  std::vector<Work*> work(2);
  std::thread([&] { Pin(0); work[0] = new Work(mib << 20); }).join();
  std::thread([&] { Pin(1); work[1] = new Work(mib << 20); }).join();
  for (const Kernel& k : kernels) {
    std::vector<double> alone[2], both[2];
    for (int r = 0; r < repeat; ++r) {
      for (int c = 0; c < 2; ++c) {
        std::thread([&, c] {
          Pin(c);
          const auto t0 = Clock::now();
          (work[c]->*k.run)();
          alone[c].push_back(Seconds(t0));
        }).join();
      }
      double t[2];
      std::vector<std::thread> threads;
      for (int c = 0; c < 2; ++c) {
        threads.emplace_back([&, c] {
          Pin(c);
          const auto t0 = Clock::now();
          (work[c]->*k.run)();
          t[c] = Seconds(t0);
        });
      }
      for (std::thread& th : threads) th.join();
      both[0].push_back(t[0]);
      both[1].push_back(t[1]);
    }
    const double a0 = Median(alone[0]), a1 = Median(alone[1]);
    const double b0 = Median(both[0]), b1 = Median(both[1]);
    // np 1 runs wherever it is put: credit it the faster CPU; np 2 waits for its slower rank.
    std::printf("%-12s %10.3f %10.3f %7.3f, %7.3f %10.2f\n", k.name, a0, a1, b0, b1,
                std::min(a0, a1) / std::max(b0, b1));
  }
  delete work[0];
  delete work[1];
  std::printf(
      "(ceiling = faster alone / slower together: the best eq. 4.1 efficiency from np 1 to np 2 "
      "for work of that kind)\n");
  return 0;
}
