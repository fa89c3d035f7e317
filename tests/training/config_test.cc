#include "training/config.h"

#include <gtest/gtest.h>

#include "util/error.h"

namespace hddnet::training {
namespace {

struct Opts {
  int batch = 8;
  double lr = 1e-3;
  bool swap = true;
  std::string name = "default";
  std::vector<int> windows = {8, 16};
  std::vector<double> lambdas = {64, 16};
  uint64_t seed = 1;
  void Visit(ConfigBinder& b) {
    b.Bind("train.batch", &batch);
    b.Bind("train.lr", &lr);
    b.Bind("loss.swap", &swap);
    b.Bind("model.name", &name);
    b.Bind("loss.windows", &windows);
    b.Bind("loss.lambdas", &lambdas);
    b.Bind("train.seed", &seed);
  }
};

Opts Read(const Config& c) {
  Opts o;
  ConfigBinder b = ConfigBinder::Reader(c);
  o.Visit(b);
  b.Finish();
  return o;
}

TEST(Config, ParsesTheTomlSubset) {
  const Config c = Config::Parse(R"(
# a comment
[train]
batch = 4   # trailing comment
lr = 2.5e-4
[loss]
swap = false
windows = [8, 16, 24, 32,]
lambdas = [64, 16.5]
[model]
name = "with # hash"
)");
  const Opts o = Read(c);
  EXPECT_EQ(o.batch, 4);
  EXPECT_DOUBLE_EQ(o.lr, 2.5e-4);
  EXPECT_FALSE(o.swap);
  EXPECT_EQ(o.name, "with # hash");
  EXPECT_EQ(o.windows, (std::vector<int>{8, 16, 24, 32}));
  EXPECT_EQ(o.lambdas, (std::vector<double>{64, 16.5}));
  EXPECT_EQ(o.seed, 1u);  // absent: default kept
}

TEST(Config, CommandLineOverridesWin) {
  Config c = Config::Parse("[train]\nbatch = 4\n");
  c.ApplyOverrides({"--train.batch=2", "--loss.windows=[8]", "--model.name=x"});
  const Opts o = Read(c);
  EXPECT_EQ(o.batch, 2);
  EXPECT_EQ(o.windows, (std::vector<int>{8}));
  EXPECT_EQ(o.name, "x");
  EXPECT_EQ(c.Origin("train.batch"), "command line");
  EXPECT_THROW(c.ApplyOverrides({"train.batch=2"}), Error);
  EXPECT_THROW(c.ApplyOverrides({"--nodot=2"}), Error);
}

TEST(Config, ResolvedTextRoundTrips) {
  Opts o;
  o.lr = 0.1 + 0.2;  // not exactly representable in short decimal
  o.name = "run a";
  o.windows = {8, 16, 24};
  o.seed = 18446744073709551615ull;
  ConfigBinder w = ConfigBinder::Writer();
  o.Visit(w);
  const std::string text = w.ToText();
  EXPECT_NE(text.find("[train]\nbatch = 8\n"), std::string::npos) << text;
  const Opts back = Read(Config::Parse(text));
  EXPECT_EQ(back.lr, o.lr);
  EXPECT_EQ(back.name, o.name);
  EXPECT_EQ(back.windows, o.windows);
  EXPECT_EQ(back.seed, o.seed);
  EXPECT_EQ(back.swap, o.swap);
}

void ExpectError(const std::string& text, const std::string& needle) {
  try {
    Read(Config::Parse(text, "my.toml"));
    FAIL() << "accepted: " << text;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(Config, ErrorsNameTheFileLineAndKey) {
  ExpectError("[train]\nbatch 4\n", "my.toml:2");
  ExpectError("batch = 4\n", "outside any [section]");
  ExpectError("[train]\nbatchh = 4\n", "unknown config key 'train.batchh' (my.toml:2)");
  ExpectError("[train]\nbatch = 4.5\n", "train.batch (my.toml:2)");
  ExpectError("[train]\nlr = fast\n", "train.lr");
  ExpectError("[loss]\nswap = maybe\n", "loss.swap");
  ExpectError("[train]\nbatch = 1\nbatch = 2\n", "set twice");
  ExpectError("[model]\nname = \"open\n", "unterminated");
  ExpectError("[a.b]\n", "bad section name");
  ExpectError("[train]\nseed = -3\n", "train.seed");
}

}  // namespace
}  // namespace hddnet::training
