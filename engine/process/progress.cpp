// The terminal progress bar.
#include "engine/process/progress.hpp"

#include <unistd.h>

#include <cstdio>

namespace dermis {

ProgressBar::ProgressBar(std::string label, bool enabled)
    : label_(std::move(label)), enabled_(enabled && ::isatty(2)), start_(std::chrono::steady_clock::now()) {}

ProgressBar::~ProgressBar() { done(); }

void ProgressBar::update(double f) {
  if (!enabled_) return;
  const int pct = static_cast<int>(f * 100.0 + 0.5);
  if (pct == last_) return;
  last_ = pct;
  const int width = 30, fill = pct * width / 100;
  std::fprintf(stderr, "\r%-12s [%.*s%*s] %3d%%", label_.c_str(), fill, "##############################", width - fill, "", pct);
  std::fflush(stderr);
}

void ProgressBar::done() {
  if (enabled_ && last_ >= 0) std::fprintf(stderr, "\r%*s\r", 60, "");
  enabled_ = false;
}

}  // namespace dermis
