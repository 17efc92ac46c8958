// Issue 26 item 2: the training options that help the image path learn, checked on their own: the random-shift
// augmentation moves the picture and repeats the edges; the cosine schedule (the default) warms up, decays and
// ends at 0.1 x lr.
#include "policy/policy.hpp"

#include <gtest/gtest.h>

#include <vector>

using namespace d2e;

namespace {
// A 6 x 6 image whose pixel (x, y) is (x, y, 7).
std::vector<uint8_t> ramp(int s) {
  std::vector<uint8_t> v(static_cast<size_t>(s * s * 3));
  for (int y = 0; y < s; ++y)
    for (int x = 0; x < s; ++x) {
      auto* p = &v[static_cast<size_t>((y * s + x) * 3)];
      p[0] = static_cast<uint8_t>(x), p[1] = static_cast<uint8_t>(y), p[2] = 7;
    }
  return v;
}
}  // namespace

TEST(PolicyAugment, ShiftMovesThePictureAndRepeatsTheEdges) {
  const int s = 6;
  const auto src = ramp(s);
  std::vector<uint8_t> dst(src.size());
  policy::shift_image(src.data(), dst.data(), s, 0, 0);
  EXPECT_EQ(dst, src);
  policy::shift_image(src.data(), dst.data(), s, 2, -1);
  for (int y = 0; y < s; ++y)
    for (int x = 0; x < s; ++x) {
      const auto* p = &dst[static_cast<size_t>((y * s + x) * 3)];
      EXPECT_EQ(p[0], std::min(x + 2, s - 1)) << x << "," << y;  // content moved left, right edge repeated
      EXPECT_EQ(p[1], std::max(y - 1, 0)) << x << "," << y;      // moved down, top row repeated
      EXPECT_EQ(p[2], 7);
    }
}

TEST(PolicyAugment, CosineScheduleWarmsUpThenDecaysToATenth) {
  policy::TrainOptions o;
  EXPECT_EQ(o.schedule, "cosine");  // the default: a constant rate never found reach's marker
  EXPECT_EQ(o.shift, 0);
  o.steps = 100;
  EXPECT_EQ(policy::warmup_steps(o), 10);  // auto: min(200, steps / 10)
  o.steps = 15000;
  EXPECT_EQ(policy::warmup_steps(o), 200);
  o.schedule = "constant";
  o.lr = 1e-3;
  o.steps = 100;
  EXPECT_DOUBLE_EQ(policy::learning_rate(o, 1), 1e-3);
  EXPECT_DOUBLE_EQ(policy::learning_rate(o, 100), 1e-3);
  o.schedule = "cosine";
  o.warmup = 10;
  EXPECT_DOUBLE_EQ(policy::learning_rate(o, 1), 1e-4);
  EXPECT_DOUBLE_EQ(policy::learning_rate(o, 5), 5e-4);
  EXPECT_DOUBLE_EQ(policy::learning_rate(o, 10), 1e-3);
  EXPECT_DOUBLE_EQ(policy::learning_rate(o, 11), 1e-3);  // decay starts at the peak
  EXPECT_NEAR(policy::learning_rate(o, 100), 1e-4, 1e-12);
  for (int step = 12; step <= 100; ++step)
    EXPECT_LT(policy::learning_rate(o, step), policy::learning_rate(o, step - 1)) << step;
  EXPECT_EQ(policy::check_train_options(o), "");
  o.warmup = -2;
  EXPECT_NE(policy::check_train_options(o).find("--warmup"), std::string::npos);
  o.warmup = 101;
  EXPECT_NE(policy::check_train_options(o).find("--warmup"), std::string::npos);
  o.warmup = 0;
  o.schedule = "step";
  EXPECT_NE(policy::check_train_options(o).find("--schedule"), std::string::npos);
  o.schedule = "cosine";
  o.shift = -1;
  EXPECT_NE(policy::check_train_options(o).find("--shift"), std::string::npos);
  o.shift = policy::kMaxShift + 1;
  EXPECT_NE(policy::check_train_options(o).find("--shift"), std::string::npos);
}
