// owl sim render: one camera image of a task's seeded initial state (or after N expert steps) as PNG.
#include "command.hpp"

#include "sim/policy.hpp"
#include "sim/render.hpp"

#include <fmt/format.h>

using namespace d2e;

// A seed is a uint64_t, which CLI11 would fill from "-1" by wrapping it to 2^64 - 1.
static const CLI::Validator kSeedRange(
    [](std::string& v) {
      const auto at = v.find_first_not_of(" \t");
      return at != std::string::npos && v[at] == '-' ? std::string("must be 0 .. 2^64 - 1, got " + v) : std::string();
    },
    "0..2^64-1");

static owl::Command render_cmd{
    "sim", "render", "Render a task's camera image to PNG", [](CLI::App& app) {
      struct Opt {
        std::string task, out, camera;
        uint64_t seed = 0;
        int size = 128, steps = 0;
      };
      auto o = std::make_shared<Opt>();
      app.add_option("task", o->task, "task id (owl sim list)")->required();
      app.add_option("--seed", o->seed, "initial-state seed")->check(kSeedRange)->capture_default_str();
      app.add_option("-o,--output", o->out, "PNG file")->required();
      app.add_option("--size", o->size, "image width and height in pixels")->capture_default_str();
      app.add_option("--camera", o->camera, "camera name (default: the policy camera; also topdown, overview)");
      app.add_option("--expert-steps", o->steps, "run the scripted expert this many steps first")
          ->capture_default_str();
      return owl::Run([o] {
        if (o->size < 8 || o->size > 4096) throw owl::UsageError("--size must be 8..4096");
        auto env = sim::make_env(o->task);
        env->reset(o->seed);
        auto expert = env->make_expert();
        for (int i = 0; i < o->steps && !env->done(); ++i) env->step(expert->act(*env));
        sim::Renderer r(env->model(), o->size, o->size);
        auto img = r.render(env->data(), o->camera.empty() ? env->task().camera : o->camera);
        sim::write_png(o->out, img);
        fmt::print(stderr, "{}: {} seed {} step {} ({}x{}){}\n", o->out, o->task, o->seed, env->steps(), o->size,
                   o->size, env->success() ? " success" : "");
        return 0;
      });
    }};
