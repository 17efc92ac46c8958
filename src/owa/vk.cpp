#include "owa/vk.hpp"

#include <array>
#include <cctype>
#include <cstdio>

namespace d2e::owa {

namespace {
struct Names {
  std::array<std::string, 256> name;
  Names() {
    auto set = [&](int code, const char* n) { name[code] = n; };
    set(1, "LBUTTON");
    set(2, "RBUTTON");
    set(3, "CANCEL");
    set(4, "MBUTTON");
    set(5, "XBUTTON1");
    set(6, "XBUTTON2");
    set(8, "BACK");
    set(9, "TAB");
    set(12, "CLEAR");
    set(13, "RETURN");
    set(16, "SHIFT");
    set(17, "CONTROL");
    set(18, "MENU");
    set(19, "PAUSE");
    set(20, "CAPITAL");
    set(21, "KANA");
    set(22, "IME_ON");
    set(23, "JUNJA");
    set(24, "FINAL");
    set(25, "KANJI");
    set(26, "IME_OFF");
    set(27, "ESCAPE");
    set(28, "CONVERT");
    set(29, "NONCONVERT");
    set(30, "ACCEPT");
    set(31, "MODECHANGE");
    set(32, "SPACE");
    set(33, "PRIOR");
    set(34, "NEXT");
    set(35, "END");
    set(36, "HOME");
    set(37, "LEFT");
    set(38, "UP");
    set(39, "RIGHT");
    set(40, "DOWN");
    set(41, "SELECT");
    set(42, "PRINT");
    set(43, "EXECUTE");
    set(44, "SNAPSHOT");
    set(45, "INSERT");
    set(46, "DELETE");
    set(47, "HELP");
    for (int d = 0; d <= 9; ++d) (name[48 + d] = "KEY_") += static_cast<char>('0' + d);
    for (int c = 0; c < 26; ++c) name[65 + c] = std::string("KEY_") + static_cast<char>('A' + c);
    set(91, "LWIN");
    set(92, "RWIN");
    set(93, "APPS");
    set(95, "SLEEP");
    for (int d = 0; d <= 9; ++d) (name[96 + d] = "NUMPAD") += static_cast<char>('0' + d);
    set(106, "MULTIPLY");
    set(107, "ADD");
    set(108, "SEPARATOR");
    set(109, "SUBTRACT");
    set(110, "DECIMAL");
    set(111, "DIVIDE");
    for (int f = 1; f <= 24; ++f) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "F%d", f);
      name[111 + f] = buf;
    }
    set(144, "NUMLOCK");
    set(145, "SCROLL");
    set(160, "LSHIFT");
    set(161, "RSHIFT");
    set(162, "LCONTROL");
    set(163, "RCONTROL");
    set(164, "LMENU");
    set(165, "RMENU");
    set(166, "BROWSER_BACK");
    set(167, "BROWSER_FORWARD");
    set(168, "BROWSER_REFRESH");
    set(169, "BROWSER_STOP");
    set(170, "BROWSER_SEARCH");
    set(171, "BROWSER_FAVORITES");
    set(172, "BROWSER_HOME");
    set(173, "VOLUME_MUTE");
    set(174, "VOLUME_DOWN");
    set(175, "VOLUME_UP");
    set(176, "MEDIA_NEXT_TRACK");
    set(177, "MEDIA_PREV_TRACK");
    set(178, "MEDIA_STOP");
    set(179, "MEDIA_PLAY_PAUSE");
    set(180, "LAUNCH_MAIL");
    set(181, "LAUNCH_MEDIA_SELECT");
    set(182, "LAUNCH_APP1");
    set(183, "LAUNCH_APP2");
    set(186, "OEM_1");
    set(187, "OEM_PLUS");
    set(188, "OEM_COMMA");
    set(189, "OEM_MINUS");
    set(190, "OEM_PERIOD");
    set(191, "OEM_2");
    set(192, "OEM_3");
    set(219, "OEM_4");
    set(220, "OEM_5");
    set(221, "OEM_6");
    set(222, "OEM_7");
    set(223, "OEM_8");
    set(226, "OEM_102");
    set(229, "PROCESSKEY");
    set(231, "PACKET");
    set(246, "ATTN");
    set(247, "CRSEL");
    set(248, "EXSEL");
    set(249, "EREOF");
    set(250, "PLAY");
    set(251, "ZOOM");
    set(252, "NONAME");
    set(253, "PA1");
    set(254, "OEM_CLEAR");
  }
};
const Names& names() {
  static const Names n;
  return n;
}
std::string upper(std::string_view s) {
  std::string u(s);
  for (auto& c : u) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return u;
}
}  // namespace

std::string_view vk_name(int64_t vk) {
  if (vk < 0 || vk > 255) return {};
  return names().name[static_cast<size_t>(vk)];
}

std::optional<int> vk_from_name(std::string_view name) {
  std::string u = upper(name);
  if (u.rfind("VK_", 0) == 0) u.erase(0, 3);
  if (u.size() == 1 && (std::isalnum(static_cast<unsigned char>(u[0])))) u = "KEY_" + u;
  for (int i = 0; i < 256; ++i)
    if (!names().name[i].empty() && names().name[i] == u) return i;
  // Common aliases.
  if (u == "ESC") return 27;
  if (u == "ENTER") return 13;
  if (u == "CTRL" || u == "CONTROL") return 17;
  if (u == "ALT") return 18;
  if (u == "CAPS" || u == "CAPSLOCK") return 20;
  if (u == "HANGUL" || u == "HANGEUL") return 21;
  if (u == "HANJA") return 25;
  return std::nullopt;
}

std::string vk_label(int64_t vk) {
  switch (vk) {
    case 27: return "ESC";
    case 8: return "BACK";
    case 9: return "TAB";
    case 13: return "ENTER";
    case 20: return "CAPS";
    case 16:
    case 160:
    case 161: return "SHIFT";
    case 17:
    case 162:
    case 163: return "CTRL";
    case 18:
    case 164:
    case 165: return "ALT";
    case 91:
    case 92: return "WIN";
    case 32: return "SPACE";
    case 38: return "\xE2\x86\x91";  // ↑
    case 40: return "\xE2\x86\x93";  // ↓
    case 37: return "\xE2\x86\x90";  // ←
    case 39: return "\xE2\x86\x92";  // →
    default: break;
  }
  auto n = vk_name(vk);
  if (n.empty()) {
    std::string q = "?";
    q += std::to_string(vk);
    return q;
  }
  if (n.rfind("KEY_", 0) == 0) n.remove_prefix(4);
  return std::string(n);
}

}  // namespace d2e::owa
