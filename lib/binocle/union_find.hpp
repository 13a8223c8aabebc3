// Disjoint sets over 0 .. n-1 (connected components of a pixel grid, of clusters that touch).
#pragma once
#include <algorithm>
#include <numeric>
#include <vector>

namespace binocle {

// The root of x in the forest `parent` (parent[r] == r at a root), halving the path on the way.
inline int find_root(int* parent, int x) {
  while (parent[x] != x) {
    parent[x] = parent[parent[x]];
    x = parent[x];
  }
  return x;
}

// Path halving; unite hangs the larger root under the smaller, so every set's root is its
// smallest member (components come out in the order of their first member). The parents live in
// `storage` (resized to n), which a caller may keep to reuse its allocation across calls.
class UnionFind {
 public:
  UnionFind(std::vector<int>& storage, size_t n) : parent_(storage) {
    parent_.resize(n);
    std::iota(parent_.begin(), parent_.end(), 0);
  }
  int find(int x) { return find_root(parent_.data(), x); }
  void unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a != b) parent_[size_t(std::max(a, b))] = std::min(a, b);
  }

 private:
  std::vector<int>& parent_;
};

}  // namespace binocle
