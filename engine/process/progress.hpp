// A progress bar on stderr, drawn only when stderr is a terminal.
#pragma once

#include <chrono>
#include <string>

namespace dermis {

class ProgressBar {
 public:
  explicit ProgressBar(std::string label, bool enabled = true);
  ~ProgressBar();
  void update(double fraction);  // thread-safe enough: called from one serial stage
  void done();

 private:
  std::string label_;
  bool enabled_;
  int last_ = -1;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace dermis
