"""The numbers of every shipped scenario that must not move, pinned as literal strings.

For the default scenario, every configs/*.yaml and a few files that mix the paper's keys
with the general ones (a paper file with an ``attack``, a ``plant`` read by gps and camera
through ``measured``, the quadrotor read by ``sensors``, every optional simulation key):

* ``physics_sha256`` (the sweep and optimize caches are keyed on it),
* ``config_sha256`` (the recorded config of every result file) and the SHA-256 of
  ``to_yaml()`` (its text, key order included),
* the SHA-256 of the bytes of ``system()``, ``plant()`` and ``matrices()`` (the bound's
  and the Monte Carlo's inputs, bit for bit) and the repr of ``names()``,
* one sweep slice key and one optimize slice key (workflows/keys.py payloads),

and the round trip ``parse_config(to_dict()) == scenario``. The literals were printed by
``python tests/test_scenario_pins.py`` on the code they pin; a change of representation
must leave every one of them as it is.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from securetrack_cli.scenario.load import default_scenario, load_config, loads_config, parse_config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

#: Files that mix the paper's keys with the general ones, or set every optional key.
MIXED = {
    "paper+bursty": """\
name: paper-bursty
attack: {model: bursty, correlation: 0.5}
wait: [0, 3]
alpha: [0.1, 0.6]
""",
    "paper+bernoulli-attack": """\
name: paper-attack
measured: [x, y, z, roll, pitch, yaw]
noise: {gps: [1, 2, 3, 4, 5, 6], camera: 5.0}
attack: {model: bernoulli}
""",
    "plant+measured": """\
name: plant-measured
plant:
  A: [[1.0, 0.1], [0.0, 1.0]]
  B: [[0.005], [0.1]]
  states: [p, v]
  sample_time: 0.1
measured: [p]
noise: {process: [0.01, 0.02], gps: 2.0, camera: 8.0, initial: [[1.0, 0.1], [0.1, 1.0]]}
simulation:
  reference: {states: [p, v], center: [1.0, 2.0]}
""",
    "plant-continuous-units": """\
name: plant-units
plant:
  time: continuous
  sample_time: 0.2
  A: [[0, 1], [0, -0.5]]
  B: [[0], [1]]
  units: [m, m/s]
sensors:
  - {name: s1, measured: [x1], noise: 1.0, jam: noise}
  - {name: s2, measured: all, noise: [4.0, 1.0]}
attack: {inflation: 3.0}
simulation:
  reference: {states: [x1, x2]}
""",
    "model+sensors": """\
name: model-sensors
model: {mass: 0.5, sample_time: 0.05}
sensors:
  - {name: gps, measured: all, noise: 1.0, jam: loss}
  - {name: camera, measured: all, noise: 4.0}
""",
    "quadrotor-own-names": """\
name: own-names
sensors:
  - {name: rtk, measured: all, noise: 0.5, jam: loss, wait: 1}
  - {name: lidar, measured: [x, y, z], noise: 2.0}
  - {name: imu, measured: [roll, pitch, yaw], noise: 0.01, always_on: true}
  - {name: uwb, measured: [x, y], noise: 3.0, jam: noise, wait: 2}
attack: {model: bursty, correlation: 0.3, inflation: 2.0}
simulation:
  reference: {states: [x, y]}
""",
    "every-simulation-key": """\
name: every-simulation-key
measured: all
simulation:
  reference: {center: [1.0, 2.0, 3.0], radius: 10.0, period: 30.0, states: [x, y, z]}
  duration: 40.0
  initial: reference
  weights: {state: 2.0, input: [1.0, 2.0, 3.0, 4.0]}
  runs: 7
  seed: 11
  plant: nonlinear
  controller: trajectory
  estimator: ekf
  alpha: 0.4
  wait: 2
  attack_schedule: [{from: 0.0, alpha: 0.1}, {from: 20.0, alpha: 0.7}]
  adaptive: {window: 20, probe: 0.1}
  robust: [0.2, 0.6]
  spoof: {sensor: gps, kind: ramp, states: [x, y], start: 10.0, stop: 30.0, rate: [0.5, 0.2]}
  detector: {type: cusum, sensors: [gps], drift: 0.4, threshold: 4.0, on_alarm: switch,
             hold: 3.0}
""",
}

#: Printed from the code of main at c2be867 (python tests/test_scenario_pins.py).
PINS = {'<default>': {'physics': '6328710e80b6d5172bd16d90163de63f217b2b7192a66effeec94d9df6312453',
               'config': 'de8806d88e9e00edcf3195267bb4f33b8617767c0976b34177b98e35d4af5b2b',
               'yaml': '60aa58fde6d0f389eab06d0b68e4ad2f85c31a2033b4995c7252af8defb6438f',
               'system': '01c860f9fb4f92bc6a43a6d459239fab5d70a3a3fa70a14149fc48d183155b61',
               'plant': 'df5842cc55ee755e3637b7b9679bc2cea0253b0d1856cb5db43c2f78ad05559f',
               'matrices': 'c51f9d27a54ba7add5ece45b39dc95713fbce7f496d5dfa4b5b0996a6dac2c92',
               'names': "Names(sensors=('gps', 'camera'), states=('x', 'y', 'z'), units=('m', "
                        "'m', 'm'), state_units=(), vehicle='UAV', paper=True)",
               'sweep_key': '4ad4e4ccd0bf532e675362037ad6dd58ce525f11a5d3ac8c570fa277e973ff25',
               'optimize_key': 'b31327556c1d5ff293c515c9ea660f46b780c31e06244110f31a92857f289da9'},
 'fixed-wing.yaml': {'physics': 'f77542ca21e71885ad93968ab03ac0b51af1d5762598516dcf7e13428d798391',
                     'config': '8feee6d057805e9c314e7844ab06e73ba9f138382c826c8d992ffc494417ac88',
                     'yaml': 'a985315fcf8df397e553ab8cc2c999f1decca17297dbc9bad307e0bb43b65a25',
                     'system': 'ff22a637e98ff5a6d7b3d6b43e4bb3e0da9053e6c2a2a89ddf015ec48db6d78b',
                     'plant': '62ea60637492ca2091fcc6761482ef514c1be1edce4e8a7b67ae0dd560a5f66f',
                     'matrices': '14700ea0d00f4e0c5530cc180c671ee0f689a4985c38ba951016a928a0aeb163',
                     'names': "Names(sensors=('gps', 'vo_camera'), states=('north', 'east', "
                              "'alt'), units=('m', 'm', 'm'), state_units=('m', 'm', 'm', "
                              "'m/s', 'm/s', 'm/s'), vehicle='', paper=False)",
                     'sweep_key': '130f1a847d83a665545e03e7cfa8ab5fc0405f35c95f6a3d17a49cd606a01997',
                     'optimize_key': '447d174c7d0d39c234095c03b97985a1ee570331d64d91fc040f10ff29653ad1'},
 'nonlinear-demo.yaml': {'physics': '875da0e902e0a89186a72d5156bd5aff0965443abdfede6fdde6d57a3c6e3bc6',
                         'config': 'ed143111826a3a06e7adb0c69cd63949c1d3fbb76dfd5c52f02917a1ace63825',
                         'yaml': 'ac979b972b095dcc317319dd237e22b5bc8ce6bd9a13a43c62d7c19a06d5e69d',
                         'system': 'eff25ff7380ae59e87143533def2cbebaa3702d1f73d2f035843a6132f0fd87e',
                         'plant': 'df5842cc55ee755e3637b7b9679bc2cea0253b0d1856cb5db43c2f78ad05559f',
                         'matrices': '2dbce008b60e4bf3451da810e80076aa97fa1ff36afc44e7e160e52eb5608895',
                         'names': "Names(sensors=('gps', 'camera'), states=('x', 'y', 'z'), "
                                  "units=('m', 'm', 'm'), state_units=(), vehicle='UAV', "
                                  'paper=True)',
                         'sweep_key': 'c2b5097ed1959e3d22bc82d469165525f370c1414f7cd2a14053b365944163e0',
                         'optimize_key': '02822cf3e69738fd736f31dbfcb4178b5f90707abdbb21ef31c3279223202d90'},
 'paper-fig2.yaml': {'physics': '6328710e80b6d5172bd16d90163de63f217b2b7192a66effeec94d9df6312453',
                     'config': 'de8806d88e9e00edcf3195267bb4f33b8617767c0976b34177b98e35d4af5b2b',
                     'yaml': '60aa58fde6d0f389eab06d0b68e4ad2f85c31a2033b4995c7252af8defb6438f',
                     'system': '01c860f9fb4f92bc6a43a6d459239fab5d70a3a3fa70a14149fc48d183155b61',
                     'plant': 'df5842cc55ee755e3637b7b9679bc2cea0253b0d1856cb5db43c2f78ad05559f',
                     'matrices': 'c51f9d27a54ba7add5ece45b39dc95713fbce7f496d5dfa4b5b0996a6dac2c92',
                     'names': "Names(sensors=('gps', 'camera'), states=('x', 'y', 'z'), "
                              "units=('m', 'm', 'm'), state_units=(), vehicle='UAV', "
                              'paper=True)',
                     'sweep_key': '4ad4e4ccd0bf532e675362037ad6dd58ce525f11a5d3ac8c570fa277e973ff25',
                     'optimize_key': 'b31327556c1d5ff293c515c9ea660f46b780c31e06244110f31a92857f289da9'},
 'quick.yaml': {'physics': '6328710e80b6d5172bd16d90163de63f217b2b7192a66effeec94d9df6312453',
                'config': '999eb9fed2cec9072d2553375d75b349176b0105ce1dbf7a846228a453c7a6fa',
                'yaml': '89dfd5927e13d6007f9ec7ca7df976f84c3411ad518e0c318dd37a22fb4cbc25',
                'system': '01c860f9fb4f92bc6a43a6d459239fab5d70a3a3fa70a14149fc48d183155b61',
                'plant': 'df5842cc55ee755e3637b7b9679bc2cea0253b0d1856cb5db43c2f78ad05559f',
                'matrices': 'c51f9d27a54ba7add5ece45b39dc95713fbce7f496d5dfa4b5b0996a6dac2c92',
                'names': "Names(sensors=('gps', 'camera'), states=('x', 'y', 'z'), units=('m', "
                         "'m', 'm'), state_units=(), vehicle='UAV', paper=True)",
                'sweep_key': '502423901f349d00aee8c7b2bd5925c5669ab79c14caf97e23d3d45420263a0b',
                'optimize_key': 'd5beb9f2f80fcae7fe8fc1dbcb86774438c4b0baee8d7bd4918fb78a532a2d35'},
 'realistic.yaml': {'physics': 'ba11189cc0c63dd9ea13ce251df2cb63981e0e5e5653fba527201c93d0247a63',
                    'config': '10ca3f5a450f55ee0bfd3cd6d92b2332a9f37f8e124f4b1e7c01902fa7687b38',
                    'yaml': 'd7dddb7debf19fa45f7398bcf05e672beb53f5a5eb63e678cbf97a6868a1c0f1',
                    'system': 'f14e665dbfd56663463576aa6fba256c47ec2e5e1a92a5fa17143f10c1457946',
                    'plant': 'df5842cc55ee755e3637b7b9679bc2cea0253b0d1856cb5db43c2f78ad05559f',
                    'matrices': 'e82668fae3467dc8aa3b9c1e2ebdba164fb24b4302dfaf7085a8be4a0b1e59c1',
                    'names': "Names(sensors=('gps', 'camera'), states=('x', 'y', 'z'), "
                             "units=('m', 'm', 'm'), state_units=(), vehicle='UAV', "
                             'paper=True)',
                    'sweep_key': '4b81d7aad7162341b8cbc4a3221331788b3a43250128132427bc1bf41ffcc030',
                    'optimize_key': 'eafb40d90a34c17c6f92306c8b0a04970bce481320d2d9fb2baebd86edc54e48'},
 'three-sensors.yaml': {'physics': 'dbfdb461f1e21c8a6ef04321d3550f6544897a2017fe62fae06402afd83146ff',
                        'config': 'f91c7519d4ce66d46fc731f1ae9ca3fae93ac353398c8bb987f885c298d08c4d',
                        'yaml': '931380d3639c9e0cc37051a43f8693d15a657f4a71bd9ab06961c5f749e1fc57',
                        'system': '3e41cefea7e5d897376e1f535f0de5b2de7832c5872cfed9db085edda3a5e14c',
                        'plant': '561aafa0eab0c10ef6d0ac51833b575e6b386160707f0d525556335f46588a60',
                        'matrices': '2b9b129dbb0e72afe4b7ce4a04f25f396540c68185a57b033b3debbe063f8253',
                        'names': "Names(sensors=('gps', 'camera', 'uwb'), states=('x', 'y'), "
                                 "units=('', ''), state_units=(), vehicle='', paper=False)",
                        'sweep_key': 'bee29101b1e3a519d0151f38607267160480277ea32e5753d8fa92921e95ff0d',
                        'optimize_key': '1657afd42c4b663257efbdc2d6dae4c9ce074ad20457ef52b40524975cd0a786'},
 'every-simulation-key': {'physics': '6328710e80b6d5172bd16d90163de63f217b2b7192a66effeec94d9df6312453',
                          'config': '7c5ddbef1177cfbddaff29800065c371c4843edab8b08e3ca21345aa52ce7657',
                          'yaml': 'd162535194c075f06bfa0c4fc2dd09fbcf1761546dd41c7667bb7d226b2f0601',
                          'system': '01c860f9fb4f92bc6a43a6d459239fab5d70a3a3fa70a14149fc48d183155b61',
                          'plant': 'df5842cc55ee755e3637b7b9679bc2cea0253b0d1856cb5db43c2f78ad05559f',
                          'matrices': 'c51f9d27a54ba7add5ece45b39dc95713fbce7f496d5dfa4b5b0996a6dac2c92',
                          'names': "Names(sensors=('gps', 'camera'), states=('x', 'y', 'z'), "
                                   "units=('m', 'm', 'm'), state_units=(), vehicle='UAV', "
                                   'paper=True)',
                          'sweep_key': '4ad4e4ccd0bf532e675362037ad6dd58ce525f11a5d3ac8c570fa277e973ff25',
                          'optimize_key': 'b31327556c1d5ff293c515c9ea660f46b780c31e06244110f31a92857f289da9'},
 'model+sensors': {'physics': '0d96fbcaf0e441483fe7a1797a224e71e25bbb9ea207ceb532cd21c6dc9c10e6',
                   'config': '577f182c6d0415d7ec58b1d499089d1716e6ca56d0ec96f1b454d1052ad57579',
                   'yaml': 'fe2edf838e41fff9a0666a495e61f55737c3f82a1cfdbbc490a0649acbdd1174',
                   'system': '27773f7a2d6077463ad54e0e0a6e7f1e2899be606ddb5489c2aeed683c8eaef6',
                   'plant': '0b2e9eb12fa131ad321f06f795b9e4e5d61c86f6fab9fbb4fcb99d905d37aa4e',
                   'matrices': '6c75476b6ab06b4f63f72c407d062f75a140f99d5a76cc346d0ffbb9e1bb6109',
                   'names': "Names(sensors=('gps', 'camera'), states=('x', 'y', 'z'), "
                            "units=('m', 'm', 'm'), state_units=(), vehicle='UAV', paper=True)",
                   'sweep_key': 'd54a2591f090e31f80501f64c6defeb6f2d2c784d4468219a548ee0ca1d96db3',
                   'optimize_key': '7dca3c60446e493cdf1d391542e02c9a73d4c61621255bf1421cb750c84eac9a'},
 'paper+bernoulli-attack': {'physics': '0e4517563058b02117424aecdeb42cdcc7bf242781891f26b66ff9aadf1df868',
                            'config': '4d6484ef582492be1f505ca6074f1f0313a0f9369f3105cd8f5fd6ff0ba28d02',
                            'yaml': '99f1d7a2b11ba5197428272c286b9c686076e178d5b30575feb09881afb10c70',
                            'system': '21ba6876b9ba33ef0a0484e25bb920a9deb8adcbaf2340ad720a9f1d5bd590e2',
                            'plant': 'df5842cc55ee755e3637b7b9679bc2cea0253b0d1856cb5db43c2f78ad05559f',
                            'matrices': 'b899eba1ecac8c10203affbe2c6dd66f3596fb8c470bfcf7206e6f453db5d84a',
                            'names': "Names(sensors=('gps', 'camera'), states=('x', 'y', 'z'), "
                                     "units=('m', 'm', 'm'), state_units=(), vehicle='UAV', "
                                     'paper=True)',
                            'sweep_key': '1ce993c48c83dc94ec82425fef84a3e70e245b1cc25d8ae71636ab9469b01781',
                            'optimize_key': '6c60eba48141ae0476e601e7dede1845914ffb72c216c03d93ce038a517e5b3c'},
 'paper+bursty': {'physics': '5b50759ed6bd076bc34f5a6bc9b3729538f78215f46c7a9aca9aa703aa5c7f0d',
                  'config': '927577437ec73a3f097b66886d79382ef8e17c99674b5055c876a941829f8654',
                  'yaml': 'a6724fa8132a0469ef626674d17215576c489d33787a00c32003ae51de7e3baf',
                  'system': '53b26dc1ccedf78fbc784e39c60998a04687cae97f2ae8cff2d592d7648b5150',
                  'plant': 'df5842cc55ee755e3637b7b9679bc2cea0253b0d1856cb5db43c2f78ad05559f',
                  'matrices': '9e188a9ad3070cbf2f043eec6ffeaff1471437b326d0ce199748c253acf8ea66',
                  'names': "Names(sensors=('gps', 'camera'), states=('x', 'y', 'z'), "
                           "units=('m', 'm', 'm'), state_units=(), vehicle='UAV', paper=True)",
                  'sweep_key': 'f3fb47145973333a3994b1806b55f9370c25053474dd13fa5b2ca7c07ba83022',
                  'optimize_key': 'cdde2783e8b554a8d5cc667b05146270f608bbace74888c0d5fbd2ed134a36b1'},
 'plant+measured': {'physics': '3b82615917af90028e6ed0c53947b4a93ef42070a53147c716c6b93f8320b450',
                    'config': '52f14d0e66ae2890e10166bb3bbf59ebcf08a08b5b2abacd09929976100d3210',
                    'yaml': '0797828f12aa46c5e919c323d9b6ab7d26b161a49fb69e4673733ff7055da594',
                    'system': 'b3b34aad7edfd764149414bf50917a23a19bf48489de6191247862568477a34c',
                    'plant': '6827f20139577c15ea2818f578e89fcb47f664cc232d359efad5b578ff896f4a',
                    'matrices': '394a218721b9d30da97fe7398dd5b731d392097ab22fb045e4654ec1339dbbd0',
                    'names': "Names(sensors=('gps', 'camera'), states=('p', 'v'), units=('', "
                             "''), state_units=(), vehicle='', paper=False)",
                    'sweep_key': 'd7cb9affb5673f626c417ff6113af12693bce7003cc92f866a21852c67722fbb',
                    'optimize_key': '619615a9256b7baea36c0ef3f22a6e012c7a4cd59848e647afb14fc187e57896'},
 'plant-continuous-units': {'physics': '4514dfe8c8824912571efd42733d11cc0630f63512c27d9230f8a0e087d1182b',
                            'config': '1c14bbac9e15801a083514cfd401a72febab52520f0387eab8442a44691ffe01',
                            'yaml': 'ad8875210f196528bc129e9172eb6174e62ff97b5e3832cdb726b2e4b084ae78',
                            'system': 'e39063f17c057feb8fa6df8595d45bded64e41119479cf7725c19f03a9a3eb09',
                            'plant': '13d4d9b58f21eb2e54b72db3ed1af4a5740942e828ae47caefd62d5f30d8cfad',
                            'matrices': 'f76eb8cfcf47c91ba0172547db961bf1dfa2ea9ed3abfedbb4c7f5c4d1e93d98',
                            'names': "Names(sensors=('s1', 's2'), states=('x1', 'x2'), "
                                     "units=('m', 'm/s'), state_units=('m', 'm/s'), "
                                     "vehicle='', paper=False)",
                            'sweep_key': 'ba62a35e4495d1ad6a23f14be8402fee674ecfb32e92bef3c061d10977d0d400',
                            'optimize_key': 'a5a43e702958bd459229d4faf51c6f42a2dff9c93f201b1a893e9d324ac283f7'},
 'quadrotor-own-names': {'physics': '279b4aadadef881a01f52924e4f4f23c9fa2ae0088b96760c1a8ef2273326627',
                         'config': 'db376407e8fdb112b7b08be228a765c58d9c684305c27e28e76da3627b70ddfb',
                         'yaml': 'fa0cdc309327196b1f5f51f04c367be357e0fad09e63103e680aa0e3ac41a0b2',
                         'system': '9ae05d02e17afd960dfd036991d9842ec920160a6978218cbc13c6f1ccfb9190',
                         'plant': 'df5842cc55ee755e3637b7b9679bc2cea0253b0d1856cb5db43c2f78ad05559f',
                         'matrices': '9e188a9ad3070cbf2f043eec6ffeaff1471437b326d0ce199748c253acf8ea66',
                         'names': "Names(sensors=('rtk', 'lidar', 'uwb'), states=('x', 'y'), "
                                  "units=('m', 'm'), state_units=('m', 'm', 'm', 'rad', 'rad', "
                                  "'rad', 'm/s', 'm/s', 'm/s', 'rad/s', 'rad/s', 'rad/s'), "
                                  "vehicle='UAV', paper=False)",
                         'sweep_key': 'ddd0a9ce1bc64a6326737161c03fdf9530545e43ab576d61777c5ab77f0d1f43',
                         'optimize_key': 'fc572b6df5f280e119c4f5b19dcf4fe77e8681f64cfecf26010ad68c36f65fd2'}}


def scenario_of(name: str):
    if name == "<default>":
        return default_scenario()
    if name in MIXED:
        return loads_config(MIXED[name], source=f"{name}.yaml")
    return load_config(CONFIGS / name)


def _sha(*parts) -> str:
    h = hashlib.sha256()
    for part in parts:
        if isinstance(part, np.ndarray):
            arr = np.ascontiguousarray(part)
            h.update(f"{arr.dtype.str}{arr.shape}".encode())
            h.update(arr.tobytes())
        else:
            h.update(repr(part).encode())
        h.update(b"|")
    return h.hexdigest()


def system_sha256(s) -> str:
    system = s.system()
    parts = [system.a, system.w, system.attack]
    for sensor in system.sensors:
        parts += [sensor.name, sensor.c, sensor.noise, sensor.jam, sensor.always_on,
                  int(sensor.wait)]
    paper = system.paper_matrices()
    parts += ["paper", paper is None] + ([] if paper is None else list(paper))
    return _sha(*parts)


def plant_sha256(s) -> str:
    plant = s.plant()
    return _sha(plant.a, plant.b, plant.sample_time, plant.states, plant.quadrotor)


def matrices_sha256(s) -> str:
    m = s.matrices()
    return _sha(*[x for k in sorted(m) for x in (k, m[k])])


def slice_keys(s) -> tuple[str, str]:
    from securetrack_cli.workflows.keys import optimize_slice_key, sweep_slice_key

    d, a = int(s.wait[-1]), float(s.alpha[-1])
    return sweep_slice_key(s, d, a), optimize_slice_key(s, d, a, "coarse")


def fingerprint(s) -> dict[str, str]:
    sweep, optimize = slice_keys(s)
    return {
        "physics": s.physics_sha256(),
        "config": s.config_sha256(),
        "yaml": hashlib.sha256(s.to_yaml().encode()).hexdigest(),
        "system": system_sha256(s),
        "plant": plant_sha256(s),
        "matrices": matrices_sha256(s),
        "names": repr(s.names()),
        "sweep_key": sweep,
        "optimize_key": optimize,
    }


NAMES = ["<default>"] + sorted(p.name for p in CONFIGS.glob("*.yaml")) + sorted(MIXED)


def test_every_shipped_config_is_pinned():
    assert sorted(PINS) == sorted(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_pinned(name):
    got = fingerprint(scenario_of(name))
    want = PINS[name]
    for what in want:
        assert got[what] == want[what], f"{name}: {what} moved"


@pytest.mark.parametrize("name", NAMES)
def test_round_trip(name):
    s = scenario_of(name)
    again = parse_config(s.to_dict(), source="round-trip")
    assert again == s
    assert again.to_dict() == s.to_dict()
    assert again.physics_sha256() == s.physics_sha256()
    assert parse_config(yaml.safe_load(s.to_yaml())) == s


if __name__ == "__main__":  # print the pins of the code as it is
    import pprint

    pprint.pprint({name: fingerprint(scenario_of(name)) for name in NAMES}, width=100,
                  sort_dicts=False)
