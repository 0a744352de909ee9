// The neighbourhoods thesis 4.4's second course needs: for each vertex a capture leaves unmapped,
// its position in the scan and the mapped scan vertices within a radius of it (the nearest
// `neighbours` of them), recorded in the skin's HOLE chunk so that any rebuild can fill it by
// RBF networks (engine/skin/hole_fill.hpp).
//
// The capture streams the scan and holds no positions: the unmapped vertices are collected
// while their tiles are mapped, and the neighbours are found when the records pass in vertex
// order, each mapped record rebuilt on the capture's own control (its position in the scan to
// float precision) and looked up in a grid over the unmapped ones. Costs nothing when every
// vertex is mapped.
#pragma once

#include <cstdint>
#include <mutex>
#include <unordered_map>
#include <vector>

#include "formats/skin.hpp"
#include "kernels/mapping.hpp"

namespace dermis {

class HoleCollector {
 public:
  // Thread-safe: records unmapped vertex `id` at xyz.
  void add(std::uint32_t id, const float* xyz);
  std::size_t size() const { return ids_.size(); }
  // Before prepare(): the vertices renumbered (a reordered skin), new = new_of_old[old].
  void renumber(const std::vector<std::uint32_t>& new_of_old) {
    for (std::uint32_t& v : ids_) v = new_of_old[v];
  }
  // After the last add(): the neighbourhood radius (absolute, > 0) and how many to keep.
  void prepare(double radius, std::size_t neighbours);

  // Neighbour candidates among records [first, first + n) rebuilt at xyz (3 per record; the
  // unmapped ones ignored). Thread-safe after prepare().
  struct Candidate {
    std::uint32_t hole;  // position in the sorted holes
    float dist2;
    std::uint32_t vertex;
    float xyz[3];
  };
  void candidates(std::uint64_t first, const MappingRecord* records, const float* xyz, std::size_t n,
                  std::vector<Candidate>* out) const;
  // Serial: keeps each hole's nearest `neighbours`.
  void merge(const std::vector<Candidate>& c);
  HoleTable table() const;

 private:
  std::uint64_t key(const float* p) const;
  std::mutex mu_;
  std::vector<std::uint32_t> ids_;
  std::vector<float> xyz_;
  double radius_ = 0, inv_cell_ = 0;
  std::size_t neighbours_ = 0;
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> grid_;  // cell -> holes
  std::vector<std::vector<Candidate>> best_;                            // per hole: a max-heap on dist2
};

}  // namespace dermis
