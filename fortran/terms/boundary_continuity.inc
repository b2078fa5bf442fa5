! Continuity of a boundary particle over its fluid neighbours (its list holds fluid j only), so
! that the walls' density, hence pressure, answers the fluid's approach (upstream SPHysics'
! dynamic boundary particles, Dalrymple & Knio 2001):
!   d rho_i/dt = sum_j m_j v_ij . grad_i W_ij
! The frame's slots are for fluid i: this term walks jl, drl, r2l itself and reads the particle
! arrays.
! reads: drl, r2l, jl, vi
! adds: drho_i
!@ boundary
do k = 1, m
  j = jl(k)
  drp = drl(k, :)
  r = sqrt(r2l(k))
  q = r * real(ker%inv_h, rk)
  include 'sph_kernel_eval.inc'
  gradw = f * drp
  dv = vi - vel(:, j)
  drho_i = drho_i + mass(j) * sum(dv * gradw)
end do
