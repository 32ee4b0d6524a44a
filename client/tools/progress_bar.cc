#include "client/tools/progress_bar.h"

#include <cstdio>
#include <string>

namespace mortar::client {

void ProgressBar::Update(uint64_t done, uint64_t total) {
  done_ = done;
  total_ = total;
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (drawn_ && now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_draw_ = now;
  Draw();
}

void ProgressBar::Draw() {
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = seconds > 0 ? static_cast<double>(done_) / seconds : 0;
  if (total_ > 0) {
    constexpr int kWidth = 30;
    const double fraction = static_cast<double>(done_) / static_cast<double>(total_);
    const int filled = static_cast<int>(fraction * kWidth);
    std::string bar(static_cast<size_t>(filled), '#');
    bar.resize(kWidth, ' ');
    std::fprintf(stderr, "\r[%s] %5.1f%% %llu/%llu rays %.3g rays/s", bar.c_str(), 100 * fraction,
                 static_cast<unsigned long long>(done_), static_cast<unsigned long long>(total_),
                 rate);
  } else {
    std::fprintf(stderr, "\r%llu rays %.3g rays/s", static_cast<unsigned long long>(done_), rate);
  }
  std::fflush(stderr);
  drawn_ = true;
}

void ProgressBar::Finish() {
  if (!enabled_ || !drawn_) return;
  Draw();
  std::fputc('\n', stderr);
  enabled_ = false;
}

}  // namespace mortar::client
