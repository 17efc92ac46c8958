// Windows virtual-key codes: names as in the reference's VK enum
// (owa.env.desktop.constants.VK: KEY_A, F1, LSHIFT, MEDIA_PLAY_PAUSE, ...).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace d2e::owa {

// Enum name of a VK code ("KEY_A", "LSHIFT"); empty for codes without a name.
std::string_view vk_name(int64_t vk);
// Code of an enum name (case-insensitive; "VK_" prefix and, for letters and digits, "KEY_" prefix optional).
std::optional<int> vk_from_name(std::string_view name);
// Short label for display (subtitles, cat): ESC, BACK, TAB, ENTER, CAPS, SHIFT, CTRL,
// ALT, WIN, SPACE, arrows, F1..F24; else the enum name without "KEY_"; "?<vk>" if unknown.
std::string vk_label(int64_t vk);

}  // namespace d2e::owa
