// VertexCache: a fixed window of vertices along the run, sliding without allocation.
#include <gtest/gtest.h>

#include "estimator/map/vertex_cache.hpp"
#include "tests/estimator/map/map_fixture.hpp"
#include "tests/support/alloc_counter.hpp"

using namespace relazy;

TEST(VertexCache, HoldsTheRequestedWindowAndEvictsFarthest) {
  const std::string p = test::temp_map_path("cache");
  test::remove_map(p);
  {
    map::MapStore s(p, map::MapStore::Mode::create);
    test::write_teach_run(s, 40);
  }
  map::MapStore s(p, map::MapStore::Mode::read_only);
  map::VertexCache cache(s, 8, 64, 4);
  ASSERT_TRUE(cache.prefetch(0, 0, 5)) << cache.error();
  EXPECT_EQ(cache.size(), 6u);
  EXPECT_EQ(cache.loads(), 6u);
  for (std::uint32_t k = 0; k <= 5; ++k) {
    const map::CachedVertex* v = cache.find({0, k});
    ASSERT_NE(v, nullptr);
    EXPECT_TRUE(test::same_vertex(v->vertex, test::make_vertex(0, k)));
    EXPECT_EQ(v->T_k_km1.has_value(), k > 0);
    if (k > 0) {
      EXPECT_EQ(v->T_k_km1->T, test::make_edge(k).T);
    }
  }
  ASSERT_TRUE(cache.prefetch(0, 4, 11));  // 6..11 new: 2 free slots, then evict 0..3
  EXPECT_EQ(cache.size(), 8u);
  EXPECT_EQ(cache.evictions(), 4u);
  for (std::uint32_t k = 0; k < 4; ++k) EXPECT_EQ(cache.find({0, k}), nullptr) << k;
  for (std::uint32_t k = 4; k <= 11; ++k) EXPECT_NE(cache.find({0, k}), nullptr) << k;
  EXPECT_FALSE(cache.prefetch(0, 0, 20));  // larger than the cache
  EXPECT_NE(cache.error().find("exceeds the cache's 8 slots"), std::string::npos);
  ASSERT_TRUE(cache.prefetch(0, 38, 45));  // clamped to the run's end
  EXPECT_NE(cache.find({0, 39}), nullptr);

  // Sliding along the whole run after warm-up: no heap allocation.
  relazy::test::AllocCounter allocs;
  for (std::uint32_t k = 0; k + 6 < 40; ++k) ASSERT_TRUE(cache.prefetch(0, k, k + 6));
  EXPECT_EQ(allocs.count(), 0u);

  map::VertexCache tiny(s, 4, 10, 4);
  EXPECT_FALSE(tiny.prefetch(0, 0, 0));
  EXPECT_NE(tiny.error().find("the cache slots hold 10"), std::string::npos) << tiny.error();
  test::remove_map(p);
}
