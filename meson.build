project('sphysics_rough', 'c', 'fortran',
  version: '0.1.0',
  meson_version: '>= 1.1',
  default_options: ['buildtype=release', 'optimization=3', 'warning_level=1'])

py = import('python').find_installation(pure: false)
py_dep = py.dependency()
omp_dep = dependency('openmp', language: 'fortran')
# MPI for runs over several processes (sph_transport_mpi.f90); without it the one-process
# transport (sph_transport_serial.f90) builds the same interface (docs/parallel.md)
mpi_dep = dependency('mpi', language: 'fortran', required: get_option('mpi'))
if mpi_dep.found()
  transport_name = 'sph_transport_mpi.f90'
else
  transport_name = 'sph_transport_serial.f90'
endif

incdir_numpy = run_command(py, ['-c', 'import numpy; print(numpy.get_include())'], check: true).stdout().strip()
incdir_f2py = run_command(py, ['-c', 'import numpy.f2py; print(numpy.f2py.get_include())'], check: true).stdout().strip()
np_dep = declare_dependency(compile_args: ['-I' + incdir_numpy, '-I' + incdir_f2py])
fortranobject_c = incdir_f2py / 'fortranobject.c'

# The core, in dependency order. Include files (*.inc) hold the specialised loop bodies.
core_names = [
  'sph_kinds.f90', transport_name, 'sph_exact_sum.f90', 'sph_timers.f90', 'sph_particles.f90', 'sph_kernels.f90',
  'sph_eos.f90', 'sph_neighbours.f90', 'sph_parallel.f90', 'sph_shifting.f90', 'sph_boundaries.f90', 'sph_forces.f90', 'sph_density_filter.f90', 'sph_mls_filter.f90',
  'sph_timestep.f90', 'sph_integrators.f90', 'sph_resolved_stress.f90', 'sph_turbulence.f90', 'sph_roughness.f90',
  'sph_density_relaxation.f90', 'sph_pressure_split.f90', 'sph_probes.f90',
  'sph_solver.f90', 'sph_api.f90',
]
core_src = []
foreach n : core_names
  core_src += files('fortran' / n)
endforeach

# The generated sources, one build step (tools/gen_core.py): the options module (options_t, the
# choice codes and every option's range check) from the option table that Python reads too, and
# the specialised loop routines (dimension x kernel x pair physics) from the axes in
# fortran/specialisations.toml and the loop bodies, one submodule per parent module; the pair
# loop's frame (sph_rates_body.inc) takes the pair terms of fortran/terms/ that the table lists.
# The tables and bodies are inputs and the generator's depfile names every file it read (the
# terms too), so editing one regenerates and recompiles what follows from it.
option_table = files('python/sphysics_rough/model/core_options.toml')
loop_bodies = files(
  'fortran/sph_rates_body.inc', 'fortran/sph_wall_velocity_body.inc', 'fortran/sph_kernel_average_body.inc',
  'fortran/sph_list_build_body.inc', 'fortran/sph_kernel_shape_body.inc', 'fortran/sph_kernel_eval.inc',
  'fortran/sph_neighbour_loop_begin.inc', 'fortran/sph_neighbour_loop_end.inc', 'fortran/sph_pair_walk.inc',
  'fortran/sph_density_relax_body.inc', 'fortran/sph_mls_body.inc')
generated_src = custom_target('core_generated',
  input: [option_table, files('fortran/sph_options_relations.inc', 'fortran/specialisations.toml')] + loop_bodies,
  output: ['sph_options.f90',
           'sph_forces_specialised.f90', 'sph_boundaries_specialised.f90', 'sph_density_filter_specialised.f90',
           'sph_neighbours_specialised.f90', 'sph_kernels_specialised.f90', 'sph_density_relaxation_specialised.f90',
           'sph_mls_filter_specialised.f90'],
  depend_files: files('tools/gen_core.py', 'tools/gen_options.py', 'tools/gen_specialisations.py'),
  depfile: 'core_generated.d',
  command: [py, files('tools/gen_core.py'), '@INPUT0@', '@INPUT1@', '@INPUT2@', '@OUTDIR@', '@OUTPUT@',
            '--depfile', '@DEPFILE@'])
options_src = generated_src[0]
core_src += generated_src
# the facts both languages share (diagnostics, error codes, probe kinds, constants): the module
# sph_manifest from the core manifest that Python reads too (tools/gen_manifest.py)
manifest_src = custom_target('core_manifest',
  input: files('python/sphysics_rough/model/core_manifest.toml'),
  output: 'sph_manifest.f90',
  depend_files: files('tools/gen_manifest.py'),
  command: [py, files('tools/gen_manifest.py'), '@INPUT@', '@OUTPUT@'])
core_src += manifest_src

fortran_flags = ['-fno-fast-math']
# the pair pass writes a dozen component-major scratch columns whose distance the compiler knows
# only at run time: let it check all of them at loop entry instead of giving up on vectorising
fortran_flags += meson.get_compiler('fortran').get_supported_arguments('--param=vect-max-version-for-alias-checks=64')
if get_option('native')
  # wider vectors for the pair loops; no contraction into FMA, so every result stays bitwise the
  # one of the portable build (tools/state_digest.py)
  fortran_flags += ['-march=native', '-ffp-contract=off']
endif
core_lib = static_library('sphcore', core_src,
  dependencies: [omp_dep, mpi_dep],
  fortran_args: fortran_flags,
  override_options: ['fortran_std=f2008'],
  pic: true)

# f90wrap wraps only the facade and the types it exposes.
wrapped_names = ['sph_particles.f90', 'sph_solver.f90', 'sph_api.f90']
wrapped_src = [options_src]
shim_names = ['f90wrap_sph_options.f90']
shim_install = [false]
foreach n : wrapped_names
  wrapped_src += files('fortran' / n)
  shim_names += 'f90wrap_' + n
  shim_install += false
endforeach

f90wrap_out = custom_target('f90wrap',
  input: wrapped_src,
  output: shim_names + ['_fortran.py'],
  command: [py, files('tools/run_f90wrap.py'), '@OUTDIR@', '@OUTPUT@', '--',
            '-m', '_fortran', '-k', files('fortran/kind_map'),
            '--f90-mod-name', 'sphysics_rough._core',
            '--auto-raise-error', 'ierr,errmsg',
            '--skip-types', 'kernel_t', 'grid_t', 'eos_t', 'pair_params_t', 'roughness_t', 'probes_t', 'parallel_t',
            '--only', 'api_resize', 'api_setup', 'api_advance', 'api_diagnostics', 'api_kernel_eval',
            'api_set_num_threads', 'api_max_threads', 'api_set_drag_profile', 'api_evaluate_rates',
            'api_get_neighbour_reference', 'api_restore_neighbour_list', 'api_set_clock',
            'api_probes_setup', 'api_probes_pending', 'api_probes_take', 'api_probes_sample_now',
            'api_free_surface_divergence',
            'api_probes_get_state', 'api_probes_set_state', 'api_phase_names', 'api_parallel_start', 'api_parallel_info', 'api_parallel_cells', 'api_update_grid', 'api_parallel_seconds',
            '--', '@INPUT@'],
  install: true,
  install_dir: shim_install + [py.get_install_dir() / 'sphysics_rough'])

shims = []
foreach i : range(shim_names.length())
  shims += f90wrap_out[i]
endforeach

f2py_out = custom_target('f2py',
  input: shims,
  output: ['_coremodule.c', '_core-f2pywrappers.f'],
  depend_files: files('tools/run_f2py.py'),
  command: [py, files('tools/run_f2py.py'), '@OUTDIR@', '--', '@INPUT@', '-m', '_core', '--lower',
            '--build-dir', '@OUTDIR@'])

py.extension_module('_core',
  [shims, f2py_out, fortranobject_c],
  link_whole: core_lib,
  dependencies: [py_dep, np_dep, omp_dep, mpi_dep],
  link_language: 'fortran',
  subdir: 'sphysics_rough',
  install: true)

# the commit the package is built from, baked in at configure time (sphysics_rough/_build_info.py):
# an installed wheel is no git checkout, so sphysics_rough.version.commit() reads it from there
git = find_program('git', required: false)
build_commit = ''
if git.found()
  described = run_command(git, '-C', meson.project_source_root(), 'describe', '--always', '--dirty', '--abbrev=12',
                          check: false)
  if described.returncode() == 0
    build_commit = described.stdout().strip()
  endif
endif
configure_file(input: 'python/sphysics_rough/_build_info.py.in', output: '_build_info.py',
  configuration: {'COMMIT': build_commit},
  install: true, install_dir: py.get_install_dir() / 'sphysics_rough')

# the package, one install per layer subpackage (docs/architecture.md)
py.install_sources(
  'python/sphysics_rough/__init__.py',
  'python/sphysics_rough/__main__.py',
  'python/sphysics_rough/case.py',
  'python/sphysics_rough/cli.py',
  'python/sphysics_rough/command.py',
  'python/sphysics_rough/completion.py',
  'python/sphysics_rough/describe.py',
  'python/sphysics_rough/errors.py',
  'python/sphysics_rough/extras.py',
  'python/sphysics_rough/run_log.py',
  'python/sphysics_rough/version.py',
  'python/sphysics_rough/extras.py',
  'docs/reference/case.schema.json',   # the JSON Schema of a case file, for editors (tools/gen_case_reference.py)
  subdir: 'sphysics_rough')

py.install_sources(
  'python/sphysics_rough/model/__init__.py',
  'python/sphysics_rough/model/axes.py',
  'python/sphysics_rough/model/case_json_schema.py',
  'python/sphysics_rough/model/case_keys.py',
  'python/sphysics_rough/model/case_keys_page.py',
  'python/sphysics_rough/model/cases.py',
  'python/sphysics_rough/model/config.py',
  'python/sphysics_rough/model/constants.py',
  'python/sphysics_rough/model/core_options.toml',
  'python/sphysics_rough/model/core_manifest.toml',
  'python/sphysics_rough/model/core_manifest.py',
  'python/sphysics_rough/model/core_resolver.py',
  'python/sphysics_rough/model/core_schema.py',
  'python/sphysics_rough/model/geometry.py',
  'python/sphysics_rough/model/key_names.py',
  'python/sphysics_rough/model/probe_kinds.py',
  'python/sphysics_rough/model/profiles.py',
  'python/sphysics_rough/model/roughness.py',
  'python/sphysics_rough/model/warmstart.py',
  subdir: 'sphysics_rough/model')

py.install_sources(
  'python/sphysics_rough/core/__init__.py',
  'python/sphysics_rough/core/_binding.py',
  'python/sphysics_rough/core/checkpoint.py',
  'python/sphysics_rough/core/export.py',
  'python/sphysics_rough/core/io.py',
  'python/sphysics_rough/core/probes.py',
  'python/sphysics_rough/core/ranks.py',
  'python/sphysics_rough/core/resources.py',
  'python/sphysics_rough/core/simulation.py',
  subdir: 'sphysics_rough/core')

py.install_sources(
  'python/sphysics_rough/instruments/__init__.py',
  'python/sphysics_rough/instruments/analysis.py',
  'python/sphysics_rough/instruments/interpolate.py',
  'python/sphysics_rough/instruments/metrics.py',
  'python/sphysics_rough/instruments/plotting.py',
  'python/sphysics_rough/instruments/reference.py',
  'python/sphysics_rough/instruments/run_folder.py',
  'python/sphysics_rough/instruments/report.py',
  'python/sphysics_rough/instruments/uniform_flow.py',
  subdir: 'sphysics_rough/instruments')

py.install_sources(
  'python/sphysics_rough/studies/__init__.py',
  'python/sphysics_rough/studies/calibrate.py',
  'python/sphysics_rough/studies/engine.py',
  'python/sphysics_rough/studies/ensembles.py',
  'python/sphysics_rough/studies/stability.py',
  'python/sphysics_rough/studies/sweep.py',
  'python/sphysics_rough/studies/tradeoff.py',
  subdir: 'sphysics_rough/studies')

py.install_sources(
  'python/sphysics_rough/legacy/__init__.py',
  'python/sphysics_rough/legacy/compare.py',
  'python/sphysics_rough/legacy/upstream.py',
  subdir: 'sphysics_rough/legacy')

install_subdir('cases', install_dir: py.get_install_dir() / 'sphysics_rough')
install_subdir('data', install_dir: py.get_install_dir() / 'sphysics_rough')
install_subdir('warmstarts', install_dir: py.get_install_dir() / 'sphysics_rough')

# Pure-Fortran unit tests (built on demand by `meson test --suite fortran`; tests/test_fortran_units.py
# runs them).
test('fortran_kernels', executable('test_kernels', 'ftest/test_kernels.f90',
  link_with: core_lib, dependencies: [omp_dep, mpi_dep], build_by_default: false), suite: 'fortran')
test('fortran_core', executable('test_core', 'ftest/test_core.f90', 'ftest/unit_checks.f90',
  link_with: core_lib, dependencies: [omp_dep, mpi_dep], build_by_default: false), suite: 'fortran')
# the pair terms one at a time against brute-force pair sums: the rates frame with a named list of
# terms only (the table's [family.rates.probe], generated for the test, not in the library)
rates_probe_src = custom_target('rates_probe',
  input: [files('fortran/specialisations.toml'), option_table],
  output: 'sph_rates_probe.f90',
  depend_files: files('tools/gen_options.py', 'tools/gen_specialisations.py'),
  depfile: 'rates_probe.d',
  command: [py, files('tools/gen_specialisations.py'), '@INPUT0@', '@OUTDIR@', '--options', '@INPUT1@',
            '--probe', 'rates', '--depfile', '@DEPFILE@'])
test('fortran_terms', executable('test_terms', 'ftest/test_terms.f90', rates_probe_src, 'ftest/unit_checks.f90',
  link_with: core_lib, dependencies: [omp_dep, mpi_dep], fortran_args: ['-fopenmp'], build_by_default: false), suite: 'fortran')
test('fortran_neighbours', executable('test_neighbours', 'ftest/test_neighbours.f90', 'ftest/unit_checks.f90',
  link_with: core_lib, dependencies: [omp_dep, mpi_dep], build_by_default: false), suite: 'fortran')
