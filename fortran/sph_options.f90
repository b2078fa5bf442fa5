!> Run options of the solver: one flat record of scalars, filled from Python, validated once.
!>
!> Axis convention: x (index 1) streamwise; in 2D index 2 is vertical (z);
!> in 3D index 2 is spanwise (y) and index 3 vertical (z).
module sph_options
  use sph_kinds, only: wp, max_dim, errmsg_len
  implicit none
  private
  public :: options_t, options_validate
  public :: kernel_cubic, kernel_wendland, visc_artificial, visc_laminar, visc_sps, visc_sps_modified
  public :: integrator_predictor_corrector, integrator_symplectic, integrator_verlet

  !> Kernel names (see sph_kernels).
  integer, parameter :: kernel_cubic = 1, kernel_wendland = 2
  !> Viscosity models: artificial, laminar (Lo & Shao), laminar + SPS (standard Smagorinsky
  !> length C_s dl, or this project's modified length max(C_s dl, f l_m(z)); sph_turbulence).
  integer, parameter :: visc_artificial = 1, visc_laminar = 2, visc_sps = 3, visc_sps_modified = 4
  !> Time integrators (see sph_integrators).
  integer, parameter :: integrator_predictor_corrector = 1, integrator_symplectic = 2
  !> Verlet (Verlet 1967, as SPHysics): one force evaluation per step, leap-frog with an Euler step every N.
  integer, parameter :: integrator_verlet = 3

  !> Every option of a run. Integers stand for logicals (0/1) to keep the binding simple.
  type options_t
    integer :: dim = 2                      !< spatial dimension, 2 or 3
    integer :: kernel = kernel_wendland
    integer :: viscosity = visc_artificial
    integer :: integrator = integrator_predictor_corrector
    real(wp) :: dx = 0.0_wp                 !< initial particle spacing [m]
    real(wp) :: h = 0.0_wp                  !< smoothing length [m]
    real(wp) :: rho0 = 1000.0_wp            !< reference density [kg/m^dim]
    real(wp) :: c0 = 0.0_wp                 !< reference speed of sound [m/s]
    real(wp) :: alpha = 0.3_wp              !< artificial viscosity coefficient
    real(wp) :: nu0 = 1.0e-6_wp             !< kinematic viscosity (laminar) [m2/s]
    real(wp) :: xsph_eps = 0.5_wp           !< XSPH coefficient
    real(wp) :: density_diffusion = 0.0_wp  !< delta of the density diffusion term (0: off; 0.1 usual)
    real(wp) :: gravity(max_dim) = 0.0_wp   !< body force per unit mass [m/s2]
    integer :: periodic(max_dim) = 0        !< 1 where the domain is periodic along that axis
    integer :: symmetry_axis = 0            !< d > 0: a free-slip symmetry plane at domain_max(d)
    real(wp) :: domain_min(max_dim) = 0.0_wp !< lower corner of the domain (period start)
    real(wp) :: domain_max(max_dim) = 0.0_wp !< upper corner of the domain (period end)
    real(wp) :: dt = 1.0e-4_wp              !< fixed (or first) time step [s]
    integer :: variable_dt = 0              !< 1: CFL / force / viscous limits every step
    real(wp) :: cfl = 0.2_wp
    real(wp) :: dt_min = 1.0e-9_wp          !< a smaller variable step stops the run [s]
    integer :: boundary_update_interval = 1 !< dynamic boundary density updated every N steps
    integer :: boundary_density_clip = 1    !< 1: boundary density never below rho0
    integer :: wall_no_slip = 1             !< 1: viscous terms see the no-slip ghost wall velocity
    integer :: shepard_interval = 0         !< Shepard density filter every N steps (0: off)
    real(wp) :: rho_min_ratio = 0.8_wp      !< a density below rho_min_ratio*rho0 stops the run
    real(wp) :: rho_max_ratio = 1.25_wp     !< a density above rho_max_ratio*rho0 stops the run
    real(wp) :: sps_cs = 0.12_wp            !< Smagorinsky constant
    real(wp) :: sps_ci = 0.0066_wp          !< isotropic (Yoshizawa) constant
    real(wp) :: sps_dl = 0.0_wp             !< SPS filter width [m]; 0: dx
    real(wp) :: sps_datum = 0.0_wp          !< modified SPS: z of the zero datum [m]
    real(wp) :: sps_depth = 0.0_wp          !< modified SPS: flow depth above the datum [m]
    real(wp) :: sps_blend = 1.0_wp          !< modified SPS: blend factor f of the mixing length
    real(wp) :: sps_wake = 0.2_wp           !< modified SPS: Coles wake strength in l_m
    !> modified SPS in 3D: y of the side walls' faces; l_m <= kappa x the distance to the nearer
    !> (no limit where they lie at -/+ huge: 2D, periodic y, or the option off)
    real(wp) :: sps_wall_y_lo = -huge(1.0_wp)
    real(wp) :: sps_wall_y_hi = huge(1.0_wp)
    real(wp) :: drag_cd = 0.0_wp            !< bed drag coefficient C_D (0: no bed drag)
    real(wp) :: wall_drag_cd = 0.0_wp       !< side-wall drag coefficient (0: none)
    real(wp) :: wall_drag_thickness = 0.0_wp !< side-wall drag layer thickness [m]
    real(wp) :: wall_drag_y(2) = 0.0_wp     !< y of the side walls (3D); hi <= lo: lower wall only
    real(wp) :: shifting = 0.0_wp           !< particle shifting coefficient A, D = A h U_max dt (0: off)
    ! upstream-compatible options (profile "sphysics-2.2", docs/upstream-differences.md)
    integer :: kernel_upstream_constants = 0 !< 1: Wendland 0.557/h^2 and 2.7852/h^3 as upstream (truncated)
    real(wp) :: tensile_dp_ratio = 0.0_wp   !< tensile correction (Monaghan 2000) with W(dp), dp = ratio h (0: off)
    integer :: sps_trace_dim = 0            !< SPS deviator subtracts trace/sps_trace_dim (0: dim; upstream 3 in 2D)
    integer :: verlet_euler_every = 40      !< Verlet: an Euler step every N steps (upstream ndt_VerletPerform)
    integer :: verlet_first_euler = 1       !< Verlet: 1 = first step is an Euler step; 0 = upstream (v^-1 = v^0)
    !> Verlet: 1 = the corrections between steps (shift, density relaxation, density filter) act on
    !> both leap-frog histories (v^n, rho^n and v^n-1, rho^n-1); 0 = on the newer only, as upstream
    integer :: verlet_sync = 0
    integer :: mls_interval = 0             !< MLS (first-order) density filter every N steps (0: off)
    integer :: seam_upstream = 0            !< 1: emulate upstream's missed x-periodic seam pairs (quirk 23)
    integer :: pressure_split = 0           !< 1: pair loop sees P - rho0 |g| (level - z) (sph_pressure_split)
    real(wp) :: pressure_split_level = 0.0_wp !< z of the hydrostatic reference's zero pressure [m]
    integer :: pressure_gradient = 0        !< 0: symmetric; 1: pair difference, gradient-corrected (fluid)
    real(wp) :: density_relax_time = 0.0_wp !< time scale of the density relaxation to the spacing [s] (0: off)
    integer :: sps_form = 0                 !< SPS: 0 stress form (upstream); 1 eddy viscosity in the pair term
  end type options_t

contains

  !> Checks every option against its allowed range; ierr /= 0 and a message naming the first bad one.
  subroutine options_validate(opt, ierr, errmsg)
    type(options_t), intent(in) :: opt
    integer, intent(out) :: ierr
    character(len=errmsg_len), intent(out) :: errmsg
    integer :: d

    ierr = 0
    errmsg = ''
    if (opt%dim < 2 .or. opt%dim > 3) then
      call fail_int('dim', opt%dim, 'must be 2 or 3'); return
    end if
    if (opt%kernel /= kernel_cubic .and. opt%kernel /= kernel_wendland) then
      call fail_int('kernel', opt%kernel, 'must be 1 (cubic) or 2 (wendland)'); return
    end if
    if (opt%viscosity < visc_artificial .or. opt%viscosity > visc_sps_modified) then
      call fail_int('viscosity', opt%viscosity, &
        'must be 1 (artificial), 2 (laminar), 3 (laminar + SPS) or 4 (laminar + modified SPS)'); return
    end if
    if (.not. (opt%sps_cs >= 0.0_wp .and. opt%sps_cs <= 1.0_wp)) then
      call fail_real('sps_cs', opt%sps_cs, 'must lie in [0, 1]'); return
    end if
    if (.not. (opt%sps_ci >= 0.0_wp .and. opt%sps_ci <= 1.0_wp)) then
      call fail_real('sps_ci', opt%sps_ci, 'must lie in [0, 1]'); return
    end if
    if (.not. (opt%sps_dl >= 0.0_wp .and. opt%sps_dl <= 100.0_wp * opt%dx)) then
      call fail_real('sps_dl', opt%sps_dl, 'must lie in [0, 100 dx] (0: dx)'); return
    end if
    if (opt%viscosity == visc_sps_modified .and. .not. (opt%sps_depth > 0.0_wp)) then
      call fail_real('sps_depth', opt%sps_depth, 'must be > 0 for the modified SPS'); return
    end if
    if (.not. (opt%sps_blend >= 0.0_wp .and. opt%sps_blend <= 10.0_wp)) then
      call fail_real('sps_blend', opt%sps_blend, 'must lie in [0, 10]'); return
    end if
    ! the ranges the Python configuration allows (config.py; tests/test_config_errors.py checks both)
    if (.not. (opt%drag_cd >= 0.0_wp .and. opt%drag_cd <= 10.0_wp)) then
      call fail_real('drag_cd', opt%drag_cd, 'must lie in [0, 10]'); return
    end if
    if (.not. (opt%wall_drag_cd >= 0.0_wp .and. opt%wall_drag_cd <= 10.0_wp)) then
      call fail_real('wall_drag_cd', opt%wall_drag_cd, 'must lie in [0, 10]'); return
    end if
    if (opt%wall_drag_cd > 0.0_wp .and. .not. (opt%wall_drag_thickness > 0.0_wp)) then
      call fail_real('wall_drag_thickness', opt%wall_drag_thickness, 'must be > 0 when wall_drag_cd > 0'); return
    end if
    if (.not. (opt%shifting >= 0.0_wp .and. opt%shifting <= 10.0_wp)) then
      call fail_real('shifting', opt%shifting, 'must lie in [0, 10] (0: off; Skillen et al. 2013 use about 2)'); return
    end if
    if (.not. (opt%density_relax_time >= 0.0_wp .and. opt%density_relax_time <= 1.0e3_wp)) then
      call fail_real('density_relax_time', opt%density_relax_time, 'must lie in [0, 1000] s (0: off)'); return
    end if
    if (opt%sps_form /= 0 .and. opt%sps_form /= 1) then
      call fail_int('sps_form', opt%sps_form, 'must be 0 (stress) or 1 (eddy viscosity)'); return
    end if
    if (opt%pressure_gradient /= 0 .and. opt%pressure_gradient /= 1) then
      call fail_int('pressure_gradient', opt%pressure_gradient, 'must be 0 (symmetric) or 1 (corrected difference)'); return
    end if
    if (opt%pressure_split /= 0 .and. opt%pressure_split /= 1) then
      call fail_int('pressure_split', opt%pressure_split, 'must be 0 (off) or 1 (hydrostatic reference)'); return
    end if
    if (opt%integrator < integrator_predictor_corrector .or. opt%integrator > integrator_verlet) then
      call fail_int('integrator', opt%integrator, 'must be 1 (predictor-corrector), 2 (symplectic) or 3 (Verlet)')
      return
    end if
    if (.not. (opt%dx > 0.0_wp)) then
      call fail_real('dx', opt%dx, 'must be > 0'); return
    end if
    if (.not. (opt%h >= 0.5_wp * opt%dx .and. opt%h <= 3.0_wp * opt%dx)) then
      call fail_real('h', opt%h, 'must lie in [0.5, 3] * dx'); return
    end if
    if (.not. (opt%rho0 > 0.0_wp)) then
      call fail_real('rho0', opt%rho0, 'must be > 0'); return
    end if
    if (.not. (opt%c0 > 0.0_wp)) then
      call fail_real('c0', opt%c0, 'must be > 0'); return
    end if
    if (.not. (opt%alpha >= 0.0_wp .and. opt%alpha <= 10.0_wp)) then
      call fail_real('alpha', opt%alpha, 'must lie in [0, 10]'); return
    end if
    if (.not. (opt%nu0 >= 0.0_wp .and. opt%nu0 <= 1.0_wp)) then
      call fail_real('nu0', opt%nu0, 'must lie in [0, 1] m2/s'); return
    end if
    if (.not. (opt%density_diffusion >= 0.0_wp .and. opt%density_diffusion <= 1.0_wp)) then
      call fail_real('density_diffusion', opt%density_diffusion, 'must lie in [0, 1]'); return
    end if
    if (.not. (opt%xsph_eps >= 0.0_wp .and. opt%xsph_eps <= 1.0_wp)) then
      call fail_real('xsph_eps', opt%xsph_eps, 'must lie in [0, 1]'); return
    end if
    if (.not. all(abs(opt%gravity) < 1.0e3_wp)) then
      call fail_real('gravity', maxval(abs(opt%gravity)), 'components must be finite and below 1000 m/s2'); return
    end if
    do d = 1, opt%dim
      if (opt%periodic(d) /= 0 .and. opt%periodic(d) /= 1) then
        call fail_int('periodic', opt%periodic(d), 'flags must be 0 or 1'); return
      end if
      if (.not. (opt%domain_max(d) > opt%domain_min(d))) then
        call fail_real('domain_max', opt%domain_max(d), 'must exceed domain_min on every axis'); return
      end if
      if (opt%periodic(d) == 1 .and. opt%domain_max(d) - opt%domain_min(d) < 6.0_wp * opt%h) then
        call fail_real('domain length (periodic axis)', opt%domain_max(d) - opt%domain_min(d), &
                       'must be at least 6 h (three neighbour cells)'); return
      end if
    end do
    if (opt%symmetry_axis < 0 .or. opt%symmetry_axis > opt%dim - 1) then
      call fail_int('symmetry_axis', opt%symmetry_axis, 'must be 0 (none) or a horizontal axis 1..dim-1'); return
    end if
    if (opt%symmetry_axis > 0) then
      if (opt%periodic(opt%symmetry_axis) == 1) then
        call fail_int('symmetry_axis', opt%symmetry_axis, 'must not be a periodic axis'); return
      end if
    end if
    if (opt%periodic(opt%dim) /= 0) then
      call fail_int('periodic', opt%periodic(opt%dim), 'the vertical axis cannot be periodic'); return
    end if
    if (.not. (opt%dt > 0.0_wp .and. opt%dt < 1.0_wp)) then
      call fail_real('dt', opt%dt, 'must lie in (0, 1) s'); return
    end if
    if (opt%variable_dt /= 0 .and. opt%variable_dt /= 1) then
      call fail_int('variable_dt', opt%variable_dt, 'must be 0 or 1'); return
    end if
    if (.not. (opt%cfl > 0.0_wp .and. opt%cfl <= 0.5_wp)) then
      call fail_real('cfl', opt%cfl, 'must lie in (0, 0.5]'); return
    end if
    if (.not. (opt%dt_min >= 0.0_wp .and. opt%dt_min < opt%dt)) then
      call fail_real('dt_min', opt%dt_min, 'must lie in [0, dt)'); return
    end if
    if (opt%boundary_update_interval < 1) then
      call fail_int('boundary_update_interval', opt%boundary_update_interval, 'must be >= 1'); return
    end if
    if (opt%boundary_density_clip /= 0 .and. opt%boundary_density_clip /= 1) then
      call fail_int('boundary_density_clip', opt%boundary_density_clip, 'must be 0 or 1'); return
    end if
    if (opt%wall_no_slip /= 0 .and. opt%wall_no_slip /= 1) then
      call fail_int('wall_no_slip', opt%wall_no_slip, 'must be 0 or 1'); return
    end if
    if (opt%shepard_interval < 0) then
      call fail_int('shepard_interval', opt%shepard_interval, 'must be >= 0 (0 = off)'); return
    end if
    if (.not. (opt%rho_min_ratio > 0.0_wp .and. opt%rho_min_ratio < 1.0_wp)) then
      call fail_real('rho_min_ratio', opt%rho_min_ratio, 'must lie in (0, 1)'); return
    end if
    if (.not. (opt%rho_max_ratio > 1.0_wp .and. opt%rho_max_ratio < 10.0_wp)) then
      call fail_real('rho_max_ratio', opt%rho_max_ratio, 'must lie in (1, 10)'); return
    end if
    if (opt%kernel_upstream_constants /= 0 .and. opt%kernel_upstream_constants /= 1) then
      call fail_int('kernel_upstream_constants', opt%kernel_upstream_constants, 'must be 0 or 1'); return
    end if
    if (.not. (opt%tensile_dp_ratio >= 0.0_wp .and. opt%tensile_dp_ratio < 2.0_wp)) then
      call fail_real('tensile_dp_ratio', opt%tensile_dp_ratio, 'must lie in [0, 2) (0: off)'); return
    end if
    if (opt%sps_trace_dim < 0 .or. opt%sps_trace_dim > 3) then
      call fail_int('sps_trace_dim', opt%sps_trace_dim, 'must be 0 (dim), 2 or 3'); return
    end if
    if (opt%verlet_euler_every < 1) then
      call fail_int('verlet_euler_every', opt%verlet_euler_every, 'must be >= 1'); return
    end if
    if (opt%verlet_first_euler /= 0 .and. opt%verlet_first_euler /= 1) then
      call fail_int('verlet_first_euler', opt%verlet_first_euler, 'must be 0 or 1'); return
    end if
    if (opt%verlet_sync /= 0 .and. opt%verlet_sync /= 1) then
      call fail_int('verlet_sync', opt%verlet_sync, 'must be 0 or 1'); return
    end if
    if (opt%mls_interval < 0) then
      call fail_int('mls_interval', opt%mls_interval, 'must be >= 0 (0 = off)'); return
    end if
    if (opt%mls_interval > 0 .and. opt%shepard_interval > 0) then
      call fail_int('mls_interval', opt%mls_interval, 'must be 0 when shepard_interval > 0 (one density filter)')
      return
    end if
    if (opt%seam_upstream /= 0 .and. opt%seam_upstream /= 1) then
      call fail_int('seam_upstream', opt%seam_upstream, 'must be 0 or 1'); return
    end if
    if (opt%seam_upstream == 1 .and. (opt%dim /= 2 .or. opt%periodic(1) /= 1)) then
      call fail_int('seam_upstream', opt%seam_upstream, 'needs dim = 2 and a periodic x axis'); return
    end if

  contains

    subroutine fail_int(name, value, rule)
      character(len=*), intent(in) :: name, rule
      integer, intent(in) :: value
      ierr = 1
      write (errmsg, '(a,a,a,i0,a,a)') 'invalid option ', name, ' = ', value, ': ', rule
    end subroutine fail_int

    subroutine fail_real(name, value, rule)
      character(len=*), intent(in) :: name, rule
      real(wp), intent(in) :: value
      ierr = 1
      write (errmsg, '(a,a,a,es12.5,a,a)') 'invalid option ', name, ' = ', value, ': ', rule
    end subroutine fail_real
  end subroutine options_validate

end module sph_options
