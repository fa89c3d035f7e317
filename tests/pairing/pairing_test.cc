#include "pairing/pairing.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <set>

#include "util/error.h"

namespace hddnet {
namespace {

namespace fs = std::filesystem;

std::set<pair_t> PairIds(const std::vector<ImagePair>& pairs) {
  std::set<pair_t> s;
  for (const auto& p : pairs) s.insert(ImagePairToPairId(p.first, p.second));
  return s;
}

TEST(Pairing, ExhaustiveBlocksCoverEveryPairOnce) {
  std::vector<image_t> ids;
  for (image_t i = 0; i < 23; ++i) ids.push_back(100 - 3 * i);  // not in id order
  for (int block : {1, 4, 5, 50}) {
    const auto pairs = ExhaustivePairs(ids, block);
    EXPECT_EQ(pairs.size(), 23u * 22 / 2) << block;
    EXPECT_EQ(PairIds(pairs).size(), pairs.size()) << block;
    for (const auto& p : pairs) {
      // The earlier image of the list first (the ratio test runs from it).
      const auto i = std::find(ids.begin(), ids.end(), p.first) - ids.begin();
      const auto j = std::find(ids.begin(), ids.end(), p.second) - ids.begin();
      EXPECT_LT(i, j);
    }
  }
  EXPECT_TRUE(ExhaustivePairs({7}, 3).empty());
  EXPECT_THROW(ExhaustivePairs(ids, 0), Error);
}

TEST(Pairing, DeduplicateTreatsBothOrdersAsOnePair) {
  int self = 0, dup = 0;
  const auto out = DeduplicatePairs({{1, 2}, {2, 1}, {3, 3}, {2, 5}, {1, 2}, {5, 2}}, &self, &dup);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0], ImagePair(1, 2));
  EXPECT_EQ(out[1], ImagePair(2, 5));
  EXPECT_EQ(self, 1);
  EXPECT_EQ(dup, 3);
}

TEST(Pairing, PairListReportsMissingNamesAndDuplicates) {
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "pairing" / "list";
  fs::remove_all(dir);
  fs::create_directories(dir);
  auto db = Database::Open((dir / "db.db").string());
  Camera cam;
  cam.model_id = kSimplePinhole;
  cam.width = 10;
  cam.height = 10;
  cam.params = {10, 5, 5};
  const camera_t c = db->WriteCamera(cam);
  std::map<std::string, image_t> id;
  for (const char* n : {"b.png", "a.png", "sub/c.png"}) {
    ImageRecord r;
    r.name = n;
    r.camera_id = c;
    id[n] = db->WriteImage(r);
  }
  std::ofstream(dir / "pairs.txt") << "# comment\n"
                                      "a.png b.png\n"
                                      "b.png a.png\n"
                                      "\n"
                                      "a.png a.png\n"
                                      "sub/c.png a.png extra columns\n"
                                      "a.png nothere.png\n"
                                      "nothere.png b.png\n"
                                      "gone.png sub/c.png\n";
  const PairList l = ReadPairList((dir / "pairs.txt").string(), *db);
  ASSERT_EQ(l.pairs.size(), 2u);
  EXPECT_EQ(l.pairs[0], ImagePair(id["a.png"], id["b.png"]));
  EXPECT_EQ(l.pairs[1], ImagePair(id["sub/c.png"], id["a.png"]));
  EXPECT_EQ(l.num_duplicates, 1);
  EXPECT_EQ(l.num_self, 1);
  EXPECT_EQ(l.missing_names, (std::vector<std::string>{"nothere.png", "gone.png"}));
  std::ofstream(dir / "bad.txt") << "a.png\n";
  try {
    ReadPairList((dir / "bad.txt").string(), *db);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.txt:1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadPairList((dir / "none.txt").string(), *db), Error);
  // Images by name, not by id.
  const auto sorted = ImagesSortedByName(*db);
  ASSERT_EQ(sorted.size(), 3u);
  EXPECT_EQ(sorted[0].name, "a.png");
  EXPECT_EQ(sorted[2].name, "sub/c.png");
}

TEST(Pairing, SequentialWindow) {
  std::vector<image_t> ids;
  for (image_t i = 1; i <= 20; ++i) ids.push_back(i);
  SequentialPairingOptions o;
  o.overlap = 3;
  o.quadratic_overlap = false;
  auto pairs = SequentialPairs(ids, o);
  EXPECT_EQ(pairs.size(), 17u * 3 + 2 + 1);
  for (const auto& p : pairs) {
    EXPECT_GT(p.second, p.first);
    EXPECT_LE(p.second - p.first, 3u);
  }
  o.quadratic_overlap = true;
  pairs = SequentialPairs(ids, o);
  const auto s = PairIds(pairs);
  EXPECT_TRUE(s.count(ImagePairToPairId(1, 5)));   // 4 = 2^2 further on
  EXPECT_TRUE(s.count(ImagePairToPairId(1, 17)));  // 16
  EXPECT_FALSE(s.count(ImagePairToPairId(1, 6)));
  EXPECT_EQ(s.size(), pairs.size());
  o.overlap = 0;
  EXPECT_THROW(SequentialPairs(ids, o), Error);
}

// Three "places", each with its own set of local-feature clusters; an image sees a random
// subset of its place's points (with noise). Retrieval must pair images of the same place.
TEST(Pairing, RetrievalFindsImagesOfTheSamePlace) {
  std::mt19937 rng(4);
  std::normal_distribution<float> n;
  const int dim = 32, places = 3, per_place = 4, points = 60;
  std::vector<FeatureDescriptors> place_points(places);
  for (auto& p : place_points) {
    p.resize(points, dim);
    for (int i = 0; i < points; ++i) {
      for (int d = 0; d < dim; ++d) p(i, d) = n(rng);
      p.row(i).normalize();
    }
  }
  std::vector<FeatureDescriptors> images;
  std::vector<image_t> ids;
  std::uniform_int_distribution<int> pick(0, points - 1);
  for (int pl = 0; pl < places; ++pl) {
    for (int k = 0; k < per_place; ++k) {
      FeatureDescriptors d(40, dim);
      for (int i = 0; i < 40; ++i) {
        d.row(i) = place_points[pl].row(pick(rng));
        for (int j = 0; j < dim; ++j) d(i, j) += 0.1f * n(rng);
        d.row(i).normalize();
      }
      images.push_back(d);
      ids.push_back(static_cast<image_t>(10 * pl + k + 1));
    }
  }
  RetrievalOptions o;
  o.num_words = 8;
  std::vector<const FeatureDescriptors*> ptrs;
  for (const auto& d : images) ptrs.push_back(&d);
  const VladCodebook cb = TrainVladCodebook(ptrs, o);
  EXPECT_EQ(cb.centers.rows(), 8);
  Eigen::MatrixXf global(images.size(), 8 * dim);
  for (size_t i = 0; i < images.size(); ++i) {
    global.row(i) = VladDescriptor(images[i], cb).transpose();
    EXPECT_NEAR(global.row(i).norm(), 1.f, 1e-5);
  }
  const auto pairs = RetrievalPairs(ids, global, per_place - 1);
  int same = 0;
  for (const auto& p : pairs) same += (p.first / 10 == p.second / 10);
  EXPECT_EQ(same, static_cast<int>(pairs.size()));
  EXPECT_EQ(pairs.size(), static_cast<size_t>(places * per_place * (per_place - 1) / 2));
  EXPECT_THROW(RetrievalPairs(ids, global.topRows(3), 2), Error);
}

// The database path streams the images (two passes, one image in memory at a time): the
// global descriptors must equal those of the in-memory codebook on the same images, with a
// sample stride above 1 and with the codebook learnt on the first images only.
TEST(Pairing, GlobalDescriptorsFromTheDatabaseEqualTheInMemoryOnes) {
  const fs::path dir = fs::path(HDDNET_TEST_TMP_DIR) / "pairing_global";
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::mt19937 rng(5);
  std::normal_distribution<float> n;
  const int dim = 16;
  std::vector<FeatureDescriptors> images;
  std::vector<image_t> ids;
  {
    auto db = Database::Open((dir / "db.db").string());
    Camera camera;
    camera.model_id = kSimplePinhole;
    camera.width = camera.height = 100;
    camera.params = {100, 50, 50};
    const camera_t c = db->WriteCamera(camera);
    for (int k = 0; k < 5; ++k) {
      FeatureDescriptors d(30 + 7 * k, dim);
      for (Eigen::Index i = 0; i < d.rows(); ++i) {
        for (int j = 0; j < dim; ++j) d(i, j) = n(rng);
        d.row(i).normalize();
      }
      ImageRecord r;
      r.name = "i" + std::to_string(k) + ".png";
      r.camera_id = c;
      const image_t id = db->WriteImage(r);
      db->WriteKeypoints(id, FeatureKeypoints(d.rows()));
      db->WriteDescriptors(id, d);
      FeatureRecord rec;
      rec.image_id = id;
      rec.descriptor_dim = dim;
      rec.num_keypoints = static_cast<int>(d.rows());
      db->WriteFeatureRecord(rec);
      images.push_back(d);
      ids.push_back(id);
    }
  }
  RetrievalOptions o;
  o.num_words = 4;
  o.max_training_descriptors = 40;  // stride 5 over all 220 descriptors, 3 over the first 3
  for (const size_t num_codebook : {images.size(), size_t{3}}) {
    std::vector<const FeatureDescriptors*> ptrs;
    for (size_t i = 0; i < num_codebook; ++i) ptrs.push_back(&images[i]);
    const VladCodebook cb = TrainVladCodebook(ptrs, o);
    const Eigen::MatrixXf global =
        ComputeGlobalDescriptors((dir / "db.db").string(), ids, o, num_codebook);
    ASSERT_EQ(global.rows(), static_cast<Eigen::Index>(ids.size()));
    for (size_t i = 0; i < images.size(); ++i)
      EXPECT_EQ(global.row(i), VladDescriptor(images[i], cb).transpose()) << num_codebook << " " << i;
  }
}

}  // namespace
}  // namespace hddnet
