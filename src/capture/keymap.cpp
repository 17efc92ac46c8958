#include "capture/keymap.hpp"

#include <array>

namespace d2e::capture {
namespace {

// Windows VK constants used below (values from the Windows SDK / owa-env-desktop constants.py).
enum Vk : int {
  kBack = 0x08,
  kTab = 0x09,
  kClear = 0x0C,
  kReturn = 0x0D,
  kPause = 0x13,
  kCapital = 0x14,
  kEscape = 0x1B,
  kSpace = 0x20,
  kPrior = 0x21,
  kNext = 0x22,
  kEnd = 0x23,
  kHome = 0x24,
  kLeft = 0x25,
  kUp = 0x26,
  kRight = 0x27,
  kDown = 0x28,
  kSnapshot = 0x2C,
  kInsert = 0x2D,
  kDelete = 0x2E,
  kLWin = 0x5B,
  kRWin = 0x5C,
  kApps = 0x5D,
  kNumpad0 = 0x60,
  kMultiply = 0x6A,
  kAdd = 0x6B,
  kSubtract = 0x6D,
  kDecimal = 0x6E,
  kDivide = 0x6F,
  kF1 = 0x70,
  kF11 = 0x7A,
  kF13 = 0x7C,
  kNumLock = 0x90,
  kScroll = 0x91,
  kLShift = 0xA0,
  kRShift = 0xA1,
  kLControl = 0xA2,
  kRControl = 0xA3,
  kLMenu = 0xA4,
  kRMenu = 0xA5,
  kVolumeMute = 0xAD,
  kVolumeDown = 0xAE,
  kVolumeUp = 0xAF,
  kMediaNext = 0xB0,
  kMediaPrev = 0xB1,
  kMediaStop = 0xB2,
  kMediaPlayPause = 0xB3,
  kOem1 = 0xBA,
  kOemPlus = 0xBB,
  kOemComma = 0xBC,
  kOemMinus = 0xBD,
  kOemPeriod = 0xBE,
  kOem2 = 0xBF,
  kOem3 = 0xC0,
  kOem4 = 0xDB,
  kOem5 = 0xDC,
  kOem6 = 0xDD,
  kOem7 = 0xDE,
  kOem102 = 0xE2,
};

struct NumpadKey {
  unsigned keycode;
  int vk_numlock_on;
  int vk_numlock_off;
};

// KP7 KP8 KP9 / KP4 KP5 KP6 / KP1 KP2 KP3 / KP0 KP.
constexpr std::array<NumpadKey, 11> kNumpad = {{
    {79, kNumpad0 + 7, kHome},
    {80, kNumpad0 + 8, kUp},
    {81, kNumpad0 + 9, kPrior},
    {83, kNumpad0 + 4, kLeft},
    {84, kNumpad0 + 5, kClear},
    {85, kNumpad0 + 6, kRight},
    {87, kNumpad0 + 1, kEnd},
    {88, kNumpad0 + 2, kDown},
    {89, kNumpad0 + 3, kNext},
    {90, kNumpad0 + 0, kInsert},
    {91, kDecimal, kDelete},
}};

constexpr std::array<int, 256> make_positional_table() {
  std::array<int, 256> t{};
  for (auto& v : t) v = kVkUnknown;
  t[9] = kEscape;
  for (unsigned i = 0; i < 9; ++i) t[10 + i] = '1' + static_cast<int>(i);  // 1..9
  t[19] = '0';
  t[20] = kOemMinus;
  t[21] = kOemPlus;
  t[22] = kBack;
  t[23] = kTab;
  const char* row1 = "QWERTYUIOP";  // keycodes 24..33
  for (unsigned i = 0; i < 10; ++i) t[24 + i] = row1[i];
  t[34] = kOem4;
  t[35] = kOem6;
  t[36] = kReturn;
  t[37] = kLControl;
  const char* row2 = "ASDFGHJKL";  // 38..46
  for (unsigned i = 0; i < 9; ++i) t[38 + i] = row2[i];
  t[47] = kOem1;
  t[48] = kOem7;
  t[49] = kOem3;
  t[50] = kLShift;
  t[51] = kOem5;
  const char* row3 = "ZXCVBNM";  // 52..58
  for (unsigned i = 0; i < 7; ++i) t[52 + i] = row3[i];
  t[59] = kOemComma;
  t[60] = kOemPeriod;
  t[61] = kOem2;
  t[62] = kRShift;
  t[63] = kMultiply;
  t[64] = kLMenu;
  t[65] = kSpace;
  t[66] = kCapital;
  for (unsigned i = 0; i < 10; ++i) t[67 + i] = kF1 + static_cast<int>(i);  // F1..F10
  t[77] = kNumLock;
  t[78] = kScroll;
  t[82] = kSubtract;
  t[86] = kAdd;
  t[94] = kOem102;
  t[95] = kF11;
  t[96] = kF11 + 1;
  t[104] = kReturn;  // KP_Enter: Windows tells it apart only by the extended flag
  t[105] = kRControl;
  t[106] = kDivide;
  t[107] = kSnapshot;
  t[108] = kRMenu;
  t[110] = kHome;
  t[111] = kUp;
  t[112] = kPrior;
  t[113] = kLeft;
  t[114] = kRight;
  t[115] = kEnd;
  t[116] = kDown;
  t[117] = kNext;
  t[118] = kInsert;
  t[119] = kDelete;
  t[121] = kVolumeMute;
  t[122] = kVolumeDown;
  t[123] = kVolumeUp;
  t[127] = kPause;
  t[133] = kLWin;
  t[134] = kRWin;
  t[135] = kApps;
  t[171] = kMediaNext;
  t[172] = kMediaPlayPause;
  t[173] = kMediaPrev;
  t[174] = kMediaStop;
  for (unsigned i = 0; i < 12; ++i) t[191 + i] = kF13 + static_cast<int>(i);  // F13..F24
  return t;
}

constexpr std::array<int, 256> kPositional = make_positional_table();

}  // namespace

int vk_from_keycode(unsigned keycode, bool numlock) {
  for (const auto& k : kNumpad)
    if (k.keycode == keycode) return numlock ? k.vk_numlock_on : k.vk_numlock_off;
  if (keycode >= kPositional.size()) return kVkUnknown;
  return kPositional[keycode];
}

int vk_from_keysym(uint32_t ks) {
  if (ks >= 'a' && ks <= 'z') return static_cast<int>(ks - 'a' + 'A');
  if (ks >= 'A' && ks <= 'Z') return static_cast<int>(ks);
  if (ks >= '0' && ks <= '9') return static_cast<int>(ks);
  if (ks >= 0xffbe && ks <= 0xffd5) return kF1 + static_cast<int>(ks - 0xffbe);       // F1..F24
  if (ks >= 0xffb0 && ks <= 0xffb9) return kNumpad0 + static_cast<int>(ks - 0xffb0);  // KP_0..9
  switch (ks) {
    case 0x20: return kSpace;
    case 0x3b: return kOem1;     // semicolon
    case 0x3d: return kOemPlus;  // equal
    case 0x2c: return kOemComma;
    case 0x2d: return kOemMinus;
    case 0x2e: return kOemPeriod;
    case 0x2f: return kOem2;    // slash
    case 0x60: return kOem3;    // grave
    case 0x5b: return kOem4;    // bracketleft
    case 0x5c: return kOem5;    // backslash
    case 0x5d: return kOem6;    // bracketright
    case 0x27: return kOem7;    // apostrophe
    case 0x3c: return kOem102;  // less
    case 0xff08: return kBack;
    case 0xff09:
    case 0xfe20: return kTab;  // Tab, ISO_Left_Tab
    case 0xff0d:
    case 0xff8d: return kReturn;  // Return, KP_Enter
    case 0xff13: return kPause;
    case 0xff14: return kScroll;
    case 0xff1b: return kEscape;
    case 0xff50:
    case 0xff95: return kHome;
    case 0xff51:
    case 0xff96: return kLeft;
    case 0xff52:
    case 0xff97: return kUp;
    case 0xff53:
    case 0xff98: return kRight;
    case 0xff54:
    case 0xff99: return kDown;
    case 0xff55:
    case 0xff9a: return kPrior;
    case 0xff56:
    case 0xff9b: return kNext;
    case 0xff57:
    case 0xff9c: return kEnd;
    case 0xff9d: return kClear;     // KP_Begin
    case 0xff61: return kSnapshot;  // Print
    case 0xff63:
    case 0xff9e: return kInsert;
    case 0xffff:
    case 0xff9f: return kDelete;
    case 0xff67: return kApps;  // Menu
    case 0xff7f: return kNumLock;
    case 0xffaa: return kMultiply;
    case 0xffab: return kAdd;
    case 0xffad: return kSubtract;
    case 0xffae: return kDecimal;
    case 0xffaf: return kDivide;
    case 0xffe1: return kLShift;
    case 0xffe2: return kRShift;
    case 0xffe3: return kLControl;
    case 0xffe4: return kRControl;
    case 0xffe5: return kCapital;
    case 0xffe9: return kLMenu;
    case 0xffea:
    case 0xfe03: return kRMenu;  // Alt_R, ISO_Level3_Shift (AltGr)
    case 0xffeb: return kLWin;
    case 0xffec: return kRWin;
    case 0x1008ff12: return kVolumeMute;
    case 0x1008ff11: return kVolumeDown;
    case 0x1008ff13: return kVolumeUp;
    case 0x1008ff17: return kMediaNext;
    case 0x1008ff16: return kMediaPrev;
    case 0x1008ff15: return kMediaStop;
    case 0x1008ff14: return kMediaPlayPause;
    default: return kVkUnknown;
  }
}

int vk_for_key(unsigned keycode, uint32_t level0_keysym, bool numlock) {
  const uint32_t ks = level0_keysym;
  const bool latin_letter = (ks >= 'a' && ks <= 'z') || (ks >= 'A' && ks <= 'Z');
  const bool digit = ks >= '0' && ks <= '9';
  if (latin_letter || digit) return vk_from_keysym(ks);
  const int vk = vk_from_keycode(keycode, numlock);
  if (vk != kVkUnknown) return vk;
  return ks != 0 ? vk_from_keysym(ks) : kVkUnknown;
}

}  // namespace d2e::capture
