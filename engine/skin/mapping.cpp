// Mapping statistics and the record of one vertex.
#include "engine/skin/mapping.hpp"

#include <algorithm>

namespace dermis {

void MappingStats::merge(const MappingStats& o) {
  vertices += o.vertices;
  mapped += o.mapped;
  inside += o.inside;
  candidates += o.candidates;
  retried += o.retried;
  by_fallback += o.by_fallback;
  visited += o.visited;
  max_error = std::max(max_error, o.max_error);
  sum_error += o.sum_error;
  max_error_thesis = std::max(max_error_thesis, o.max_error_thesis);
  max_error_exact = std::max(max_error_exact, o.max_error_exact);
  sum_error_thesis += o.sum_error_thesis;
}

// Reconstruction error of a chosen mapping with the other direction, for the report.
void record_mapping(const Candidate* best, const MappingTriangle* t, const float* p, Direction chosen, bool retried,
                    MappingStats* s, MappingRecord* out) {
  ++s->vertices;
  if (!best) {
    *out = {kNoTriangle, 0, 0, 0};
    return;
  }
  *out = {best->triangle, static_cast<float>(best->u), static_cast<float>(best->v), static_cast<float>(best->d)};
  ++s->mapped;
  s->retried += retried;
  s->inside += best->inside;
  s->max_error = std::max(s->max_error, best->error);
  s->sum_error += best->error;
  const Vec3 V = load3(p);
  Candidate other;
  const Direction o = chosen == Direction::kExact ? Direction::kThesis : Direction::kExact;
  const double e_other = map_point(*t, best->triangle, V, o, &other) ? other.error : 0;
  const double e_thesis = chosen == Direction::kThesis ? best->error : e_other;
  const double e_exact = chosen == Direction::kExact ? best->error : e_other;
  s->max_error_thesis = std::max(s->max_error_thesis, e_thesis);
  s->max_error_exact = std::max(s->max_error_exact, e_exact);
  s->sum_error_thesis += e_thesis;
}

}  // namespace dermis
