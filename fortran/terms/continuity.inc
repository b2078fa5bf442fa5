! Continuity: the density rate of a fluid particle from its neighbours' relative velocity,
!   d rho_i/dt = sum_j m_j v_ij . grad_i W_ij
! (Monaghan 1992; upstream SPHysics' continuity equation).
! reads: n_mass, dv, gradw
! sets: t_drho
!@ pair
t_drho(k) = n_mass(k) * sum(dv * gradw)
