#include "hal/can/can_text.hpp"

#include <gtest/gtest.h>

namespace relazy::hal::can {
namespace {

std::string fmt(const msg::CanFrame& f) {
  char b[40];
  format_can_text(f, b, sizeof b);
  return b;
}

TEST(CanText, ParsesCanUtilsNotation) {
  auto f = parse_can_text("201#0F00E8030000");
  ASSERT_TRUE(f);
  EXPECT_EQ(f->can_id, 0x201u);
  EXPECT_EQ(f->len, 6);
  EXPECT_EQ(f->data[2], 0xE8);
  f = parse_can_text("18FF0102#de.ad.be.ef");
  ASSERT_TRUE(f);
  EXPECT_EQ(f->can_id, 0x18FF0102u | msg::CanFrame::kEffFlag);
  EXPECT_EQ(f->len, 4);
  f = parse_can_text("000#");
  ASSERT_TRUE(f);
  EXPECT_EQ(f->len, 0);
  f = parse_can_text("123#R4");
  ASSERT_TRUE(f);
  EXPECT_EQ(f->can_id, 0x123u | msg::CanFrame::kRtrFlag);
  EXPECT_EQ(f->len, 4);
}

TEST(CanText, RejectsBadSyntaxWithOffset) {
  std::size_t at = 99;
  EXPECT_FALSE(parse_can_text("2010F00", &at));
  EXPECT_FALSE(parse_can_text("20#00", &at));
  EXPECT_EQ(at, 2u);
  EXPECT_FALSE(parse_can_text("201#0G", &at));
  EXPECT_EQ(at, 5u);
  EXPECT_FALSE(parse_can_text("201#000", &at));
  EXPECT_FALSE(parse_can_text("201#000102030405060708", &at));
  EXPECT_FALSE(parse_can_text("800#00", &at));
}

TEST(CanText, FormatsAndRoundTrips) {
  for (const char* s : {"201#0F00E8030000", "18FF0102#DEADBEEF", "7FF#", "123#R", "123#R8"}) {
    auto f = parse_can_text(s);
    ASSERT_TRUE(f) << s;
    EXPECT_EQ(fmt(*f), s);
  }
  msg::CanFrame err;
  err.can_id = msg::CanFrame::kErrFlag | 0x40;
  err.len = 8;
  EXPECT_EQ(fmt(err), "20000040#0000000000000000");
}

}  // namespace
}  // namespace relazy::hal::can
