// Model sizes: body offsets, joint rows, the mass diagonal.
#include <stdexcept>

#include "twinbody/joint_list.hpp"
#include "twinbody/kernels.hpp"

namespace twinbody {

void Model::finalize() {
  nq = nv = nc = nnorm = 0;
  for (Body& b : bodies) {
    if (b.kind == BodyKind::Spatial) {
      b.nq = 7;
      b.nv = 6;
      b.inorm = nnorm++;
    } else if (b.kind == BodyKind::Particle) {
      b.nq = b.nv = dim;
      b.inorm = -1;
    } else {
      b.nq = b.nv = 3;
    }
    b.iq = nq;
    b.iv = nv;
    nq += b.nq;
    nv += b.nv;
  }
  nmotions = 0;
  for (JointDef& j : joints) {
    j.rows = joint_info(j.type).rows;
    j.row = nc;
    nc += j.rows;
    if (joint_info(j.type).motion) {
      ++nmotions;
    } else if (nmotions) {
      throw std::invalid_argument("joint '" + j.name + "' after a motion row: motions come after the joints");
    }
  }
  mass.resize(nv);
  mass_diagonal(*this, mass.data());
}

}  // namespace twinbody
