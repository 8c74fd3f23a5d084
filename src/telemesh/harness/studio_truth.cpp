#include "telemesh/harness/studio_truth.hpp"

#include <utility>

#include "telemesh/eval/visibility.hpp"

namespace telemesh::harness {

Expected<StudioCapture> RenderStudio(const sim::StudioConfig& config, int frames, int eval_every,
                                     const Parallel& pool) {
  TELEMESH_ASSIGN_OR_RETURN(auto studio, sim::Studio::Create(config, pool));
  StudioCapture c;
  c.rig = studio->rig();
  sim::StudioTruth truth;
  for (int i = 0; i < frames; ++i) {
    FrameSet set;
    const bool eval = eval_every > 0 && i % eval_every == eval_every / 2;
    TELEMESH_RETURN_IF_ERROR(studio->Render(i, pool, set, eval ? &truth : nullptr));
    c.sets.push_back(std::move(set));
    if (!eval) continue;
    TriangleMesh person;
    for (const sim::Person& p : studio->scene().people) {
      const auto base = static_cast<std::uint32_t>(person.positions.size());
      person.positions.insert(person.positions.end(), p.posed.positions.begin(),
                              p.posed.positions.end());
      for (Triangle t : p.posed.triangles) {
        person.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
      }
    }
    std::vector<eval::ReferenceView> views;
    for (std::size_t k = 0; k < studio->true_rig().size(); ++k) {
      views.push_back({&studio->true_rig().sensors[k].depth_camera, truth.T_world_depth[k],
                       &truth.views[k].depth, nullptr, 0});
    }
    c.visible.push_back(eval::VisibleSubmesh(person, views));
    c.truth.push_back(std::move(person));
    c.evaluated.push_back(static_cast<std::size_t>(i));
  }
  return c;
}

}  // namespace telemesh::harness
