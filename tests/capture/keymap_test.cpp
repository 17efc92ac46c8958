// Keycode -> VK mapping against the table in ocap.md section 3.4 (X keycodes: evdev, US).
#include "capture/keymap.hpp"

#include <gtest/gtest.h>

#include <set>

using namespace d2e::capture;

namespace {
struct Row {
  unsigned keycode;
  int vk;
  const char* name;
};

void expect_rows(std::initializer_list<Row> rows, bool numlock = false) {
  for (const auto& r : rows) EXPECT_EQ(vk_from_keycode(r.keycode, numlock), r.vk) << r.name << " keycode " << r.keycode;
}
}  // namespace

TEST(Keymap, Letters) {
  const unsigned kc[26] = {38, 56, 54, 40, 26, 41, 42, 43, 31, 44, 45, 46, 58,
                           57, 32, 33, 24, 27, 39, 28, 30, 55, 25, 53, 29, 52};  // a..z
  for (int i = 0; i < 26; ++i) {
    EXPECT_EQ(vk_from_keycode(kc[i], false), 'A' + i) << char('a' + i);
    EXPECT_EQ(vk_for_key(kc[i], 'a' + i, false), 'A' + i) << char('a' + i);
  }
}

TEST(Keymap, Digits) {
  for (int i = 1; i <= 9; ++i) EXPECT_EQ(vk_from_keycode(9 + i, false), '0' + i);
  EXPECT_EQ(vk_from_keycode(19, false), '0');
}

TEST(Keymap, FunctionKeys) {
  for (int i = 0; i < 10; ++i) EXPECT_EQ(vk_from_keycode(67 + i, false), 0x70 + i) << "F" << i + 1;
  EXPECT_EQ(vk_from_keycode(95, false), 0x7A);
  EXPECT_EQ(vk_from_keycode(96, false), 0x7B);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(vk_from_keycode(191 + i, false), 0x7C + i) << "F" << i + 13;
}

TEST(Keymap, ArrowsAndNavigation) {
  expect_rows({{113, 0x25, "Left"},
               {111, 0x26, "Up"},
               {114, 0x27, "Right"},
               {116, 0x28, "Down"},
               {110, 0x24, "Home"},
               {115, 0x23, "End"},
               {112, 0x21, "Prior"},
               {117, 0x22, "Next"},
               {118, 0x2D, "Insert"},
               {119, 0x2E, "Delete"}});
}

TEST(Keymap, LeftRightModifiers) {
  expect_rows({{50, 0xA0, "Shift_L"},
               {62, 0xA1, "Shift_R"},
               {37, 0xA2, "Control_L"},
               {105, 0xA3, "Control_R"},
               {64, 0xA4, "Alt_L"},
               {108, 0xA5, "Alt_R"},
               {133, 0x5B, "Super_L"},
               {134, 0x5C, "Super_R"},
               {135, 0x5D, "Menu"},
               {66, 0x14, "Caps_Lock"},
               {77, 0x90, "Num_Lock"},
               {78, 0x91, "Scroll_Lock"}});
}

TEST(Keymap, EditingAndSystemKeys) {
  expect_rows({{9, 0x1B, "Escape"},
               {23, 0x09, "Tab"},
               {22, 0x08, "BackSpace"},
               {36, 0x0D, "Return"},
               {104, 0x0D, "KP_Enter"},
               {65, 0x20, "space"},
               {107, 0x2C, "Print"},
               {127, 0x13, "Pause"}});
}

TEST(Keymap, Punctuation) {
  expect_rows({{47, 0xBA, "semicolon"},
               {21, 0xBB, "equal"},
               {59, 0xBC, "comma"},
               {20, 0xBD, "minus"},
               {60, 0xBE, "period"},
               {61, 0xBF, "slash"},
               {49, 0xC0, "grave"},
               {34, 0xDB, "bracketleft"},
               {51, 0xDC, "backslash"},
               {35, 0xDD, "bracketright"},
               {48, 0xDE, "apostrophe"},
               {94, 0xE2, "less (ISO 102nd key)"}});
}

TEST(Keymap, NumpadDependsOnNumLock) {
  const unsigned kp[10] = {90, 87, 88, 89, 83, 84, 85, 79, 80, 81};  // KP0..KP9
  for (int i = 0; i < 10; ++i) EXPECT_EQ(vk_from_keycode(kp[i], true), 0x60 + i) << "KP" << i;
  EXPECT_EQ(vk_from_keycode(91, true), 0x6E);  // KP_Decimal
  expect_rows({{90, 0x2D, "KP_Insert"},
               {87, 0x23, "KP_End"},
               {88, 0x28, "KP_Down"},
               {89, 0x22, "KP_Next"},
               {83, 0x25, "KP_Left"},
               {84, 0x0C, "KP_Begin -> VK_CLEAR"},
               {85, 0x27, "KP_Right"},
               {79, 0x24, "KP_Home"},
               {80, 0x26, "KP_Up"},
               {81, 0x21, "KP_Prior"},
               {91, 0x2E, "KP_Delete"}},
              false);
  for (bool nl : {false, true}) {
    EXPECT_EQ(vk_from_keycode(63, nl), 0x6A);
    EXPECT_EQ(vk_from_keycode(86, nl), 0x6B);
    EXPECT_EQ(vk_from_keycode(82, nl), 0x6D);
    EXPECT_EQ(vk_from_keycode(106, nl), 0x6F);
  }
}

TEST(Keymap, MediaKeys) {
  expect_rows({{121, 0xAD, "Mute"},
               {122, 0xAE, "VolDown"},
               {123, 0xAF, "VolUp"},
               {171, 0xB0, "Next"},
               {173, 0xB1, "Prev"},
               {174, 0xB2, "Stop"},
               {172, 0xB3, "Play"}});
}

TEST(Keymap, WholeTableIsInjectiveExceptKnownDuplicatesAndInRange) {
  // Every mapped keycode gives a VK in 1..255; the only VKs shared by two keycodes are Return
  // (main + keypad Enter), as on Windows.
  std::multiset<int> seen;
  for (unsigned kc = 0; kc < 300; ++kc) {
    const int vk = vk_from_keycode(kc, true);
    if (vk == kVkUnknown) continue;
    EXPECT_GE(vk, 1) << kc;
    EXPECT_LE(vk, 255) << kc;
    seen.insert(vk);
  }
  for (int vk : seen) {
    if (vk == 0x0D) continue;
    EXPECT_EQ(seen.count(vk), 1u) << "VK " << vk;
  }
  EXPECT_EQ(seen.count(0x0D), 2u);
  EXPECT_EQ(vk_from_keycode(0, false), kVkUnknown);
  EXPECT_EQ(vk_from_keycode(8, false), kVkUnknown);
  EXPECT_EQ(vk_from_keycode(255, false), kVkUnknown);
  EXPECT_EQ(vk_from_keycode(100000, false), kVkUnknown);
}

TEST(Keymap, LettersFollowTheLayout) {
  // AZERTY: the key at US 'Q' (24) produces 'a' -> VK 'A'; digits row gives ampersand etc. ->
  // positional digits (as Windows AZERTY reports VK '1' for that key).
  EXPECT_EQ(vk_for_key(24, 'a', false), 'A');
  EXPECT_EQ(vk_for_key(38, 'q', false), 'Q');
  EXPECT_EQ(vk_for_key(10, '&', false), '1');
  // Non-letter keys stay positional whatever the keysym.
  EXPECT_EQ(vk_for_key(50, 0xffe1, false), 0xA0);
  EXPECT_EQ(vk_for_key(87, 0xff9c, true), 0x61);
  EXPECT_EQ(vk_for_key(87, 0xff9c, false), 0x23);
}

TEST(Keymap, KeysymFallbackForUnmappedKeycodes) {
  // e.g. the spare keycodes `xdotool type` remaps on the fly
  EXPECT_EQ(vk_for_key(250, 'x', false), 'X');
  EXPECT_EQ(vk_for_key(250, 0xffbe, false), 0x70);  // F1
  EXPECT_EQ(vk_for_key(250, 0xffd5, false), 0x87);  // F24
  EXPECT_EQ(vk_for_key(250, 0xff0d, false), 0x0D);
  EXPECT_EQ(vk_for_key(250, 0xffe4, false), 0xA3);
  EXPECT_EQ(vk_for_key(250, 0xfe03, false), 0xA5);  // AltGr
  EXPECT_EQ(vk_for_key(250, 0x3b, false), 0xBA);
  EXPECT_EQ(vk_for_key(250, 0xffb5, false), 0x65);  // KP_5
  EXPECT_EQ(vk_for_key(250, 0x1008ff14, false), 0xB3);
  EXPECT_EQ(vk_for_key(250, 0, false), kVkUnknown);
  EXPECT_EQ(vk_for_key(250, 0x20ac, false), kVkUnknown);  // EuroSign
  EXPECT_EQ(vk_from_keysym('A'), 'A');
  EXPECT_EQ(vk_from_keysym('7'), '7');
}
