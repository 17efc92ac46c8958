// The commands that need libtorch or MuJoCo live in owl-full (apps/owl/CMakeLists.txt says why).
// `owl` lists them in its help from the table below and hands them to owl-full (main.cpp); the test
// apps.owl_full_help checks that both programs print the same help, so keep the descriptions here
// equal to those in idm_train.cpp, idm_label.cpp and sim_*.cpp.
#include "command.hpp"

static owl::Group sim_group{"sim", "MuJoCo tasks: list, render, scripted-expert demos, policy training and evaluation"};

#ifndef D2E_OWL_FULL
#ifdef D2E_FULL_IDM
static owl::FullCommand idm_train{"idm", "train",
                                  "Train the Generalist-IDM (ViT + Qwen2.5-shaped LM) on FSL datasets with NEP-tau"};
static owl::FullCommand idm_label{
    "idm", "label",
    "Pseudo-label videos (any container/codec) or OWAMcap screen topics with a trained IDM (Algorithm 1)"};
#endif
#ifdef D2E_FULL_SIM
static owl::FullCommand sim_demos{"sim", "demos", "Write scripted-expert demonstrations (layout: docs/sim.md)"};
static owl::FullCommand sim_eval{"sim", "eval", "Evaluate a policy: success % per task over seeded episodes"};
static owl::FullCommand sim_list{"sim", "list", "List the simulated tasks"};
static owl::FullCommand sim_render{"sim", "render", "Render a task's camera image to PNG"};
#endif
#ifdef D2E_FULL_POLICY
static owl::FullCommand sim_train{"sim", "train",
                                  "Train the chunked L1-regression policy on sim demos (from scratch or a backbone)"};
#endif
#endif
