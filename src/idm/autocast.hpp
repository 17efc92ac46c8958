// Mixed precision of the IDM's forward passes (training and labeling): bfloat16 autocast.
#pragma once

#include <ATen/autocast_mode.h>
#include <torch/torch.h>

namespace d2e::idm {

// The forward pass in bfloat16 (autocast) while alive, on the calling thread (autocast state is per
// thread); parameters, gradients and optimizer state stay fp32. Nests: the state before is restored.
class Autocast {
 public:
  Autocast(bool on, const torch::Device& d) : on_(on), cuda_(d.is_cuda()) {
    if (!on_) return;
    if (cuda_) {
      was_ = at::autocast::is_enabled();
      at::autocast::set_autocast_gpu_dtype(at::kBFloat16);
      at::autocast::set_enabled(true);
    } else {
      was_ = at::autocast::is_cpu_enabled();
      at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
      at::autocast::set_cpu_enabled(true);
    }
  }
  ~Autocast() {
    if (!on_ || was_) return;
    if (cuda_) at::autocast::set_enabled(false);
    else at::autocast::set_cpu_enabled(false);
    at::autocast::clear_cache();
  }
  Autocast(const Autocast&) = delete;
  Autocast& operator=(const Autocast&) = delete;

 private:
  bool on_, cuda_, was_ = false;
};

}  // namespace d2e::idm
