#include "database/database.h"
#include "database_fixture.h"
#include "testing/colmap_schemas.h"
#include "testing/error_text.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>

#include "util/error.h"
#include "util/misc.h"

namespace hddnet {
namespace {

using namespace database_test;  // NOLINT: the shared test helpers

TEST(Database, MatchesSwapColumnsForTheLargerIdFirst) {
  auto db = Database::Open(TestDir() + "/db.db");
  std::mt19937 rng(6);
  const image_t id1 = AddImage(db.get(), "a.jpg", 50, 8, &rng);
  const image_t id2 = AddImage(db.get(), "b.jpg", 60, 8, &rng);
  const image_t id3 = AddImage(db.get(), "c.jpg", 70, 8, &rng);
  ASSERT_LT(id1, id2);
  const FeatureMatches m21 = {{3, 40}, {59, 0}, {10, 11}};  // indices (in id2, in id1)
  db->WriteMatches(id2, id1, m21);
  EXPECT_TRUE(db->ExistsMatches(id1, id2));
  EXPECT_TRUE(db->ExistsMatches(id2, id1));
  EXPECT_EQ(db->ReadMatches(id2, id1), m21);
  const FeatureMatches m12 = db->ReadMatches(id1, id2);
  ASSERT_EQ(m12.size(), 3u);
  for (size_t i = 0; i < m21.size(); ++i) {
    EXPECT_EQ(m12[i].first, m21[i].second);
    EXPECT_EQ(m12[i].second, m21[i].first);
  }
  // Raw blob: uint32 N x 2, column 0 = keypoints of the smaller id.
  RawDb raw(db->path());
  const auto row = raw.ReadBlob("matches", "pair_id",
                                static_cast<int64_t>(ImagePairToPairId(id1, id2)));
  EXPECT_EQ(row.rows, 3);
  EXPECT_EQ(row.cols, 2);
  ASSERT_EQ(row.data.size(), 3u * 2u * 4u);
  uint32_t blob[6];
  std::memcpy(blob, row.data.data(), sizeof(blob));
  EXPECT_EQ(blob[0], 40u);
  EXPECT_EQ(blob[1], 3u);
  EXPECT_EQ(blob[2], 0u);
  EXPECT_EQ(blob[3], 59u);
  // In-order writes are not swapped.
  db->WriteMatches(id1, id3, {{1, 2}});
  const auto row13 = raw.ReadBlob("matches", "pair_id",
                                  static_cast<int64_t>(ImagePairToPairId(id1, id3)));
  ASSERT_EQ(row13.data.size(), 8u);
  std::memcpy(blob, row13.data.data(), 8);
  EXPECT_EQ(blob[0], 1u);
  EXPECT_EQ(blob[1], 2u);
  EXPECT_EQ(db->NumMatchesRows(), 2u);
  EXPECT_TRUE(db->ReadMatches(id2, id3).empty());

  EXPECT_THROW(db->WriteMatches(id1, id2, m12), Error);   // already there
  EXPECT_THROW(db->WriteMatches(id1, id1, {}), Error);    // self pair
  EXPECT_THROW(db->WriteMatches(id2, id3, {{60, 0}}), Error);  // index out of range
  EXPECT_THROW(db->WriteMatches(id2, 999, {}), Error);    // no keypoints
  EXPECT_FALSE(db->ExistsMatches(id2, id3));
}

TEST(Database, TwoViewGeometryRoundTripInBothOrders) {
  auto db = Database::Open(TestDir() + "/db.db");
  std::mt19937 rng(7);
  const image_t id1 = AddImage(db.get(), "a.jpg", 20, 8, &rng);
  const image_t id2 = AddImage(db.get(), "b.jpg", 20, 8, &rng);
  TwoViewGeometry g;
  g.config = kTwoViewCalibrated;
  g.inlier_matches = {{1, 2}, {5, 19}};
  g.F << 0, -1, 2, 1, 0, -3, -2, 3, 0;
  g.E << 1, 2, 3, 4, 5, 6, 7, 8, 10;
  g.H << 2, 0, 5, 0, 2, -1, 0, 0, 1;
  db->WriteTwoViewGeometry(id2, id1, g);  // given in the (id2, id1) order
  EXPECT_TRUE(db->ExistsTwoViewGeometry(id1, id2));
  EXPECT_EQ(db->NumTwoViewGeometryRows(), 1u);
  const auto same = db->ReadTwoViewGeometry(id2, id1);
  ASSERT_TRUE(same.has_value());
  EXPECT_EQ(same->config, kTwoViewCalibrated);
  EXPECT_EQ(same->inlier_matches, g.inlier_matches);
  EXPECT_TRUE(same->F.isApprox(g.F));
  EXPECT_TRUE(same->E.isApprox(g.E));
  EXPECT_TRUE(same->H.isApprox(g.H));
  const auto other = db->ReadTwoViewGeometry(id1, id2);
  ASSERT_TRUE(other.has_value());
  EXPECT_EQ(other->inlier_matches, (FeatureMatches{{2, 1}, {19, 5}}));
  EXPECT_TRUE(other->F.isApprox(g.F.transpose()));
  EXPECT_TRUE(other->E.isApprox(g.E.transpose()));
  EXPECT_TRUE((other->H * g.H).isApprox(Eigen::Matrix3d::Identity()));
  EXPECT_FALSE(db->ReadTwoViewGeometry(id1, 99).has_value());
  // Stored blob: column 0 belongs to the smaller id; F stored row-major for (id1, id2).
  RawDb raw(db->path());
  const auto row = raw.ReadBlob("two_view_geometries", "pair_id",
                                static_cast<int64_t>(ImagePairToPairId(id1, id2)));
  ASSERT_EQ(row.data.size(), 16u);
  uint32_t first[2];
  std::memcpy(first, row.data.data(), 8);
  EXPECT_EQ(first[0], 2u);
  EXPECT_EQ(first[1], 1u);
  EXPECT_EQ(raw.Scalar("SELECT length(F) FROM two_view_geometries"), "72");
  EXPECT_EQ(raw.Scalar("SELECT length(qvec) || ',' || length(tvec) FROM two_view_geometries"),
            "32,24");
  EXPECT_THROW(db->WriteTwoViewGeometry(id1, id2, g), Error);
  db->ClearTwoViewGeometries();
  EXPECT_EQ(db->NumTwoViewGeometryRows(), 0u);
}

}  // namespace
}  // namespace hddnet
