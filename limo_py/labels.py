"""Semantic label ids used by the synthetic sequences and the pipeline.

The ids are Cityscapes label ids, the label set of the segmentation network LIMO used, so that a real
segmentation (for example a Cityscapes-trained model run over KITTI) can be dropped into the label folder.
"""

ROAD = 7
SIDEWALK = 8
BUILDING = 11
POLE = 17
VEGETATION = 21
TERRAIN = 22
SKY = 23
PERSON = 24
RIDER = 25
CAR = 26
TRUCK = 27
BUS = 28
BICYCLE = 33

#: Classes whose features are rejected because the objects may move.
DYNAMIC_LABELS: tuple[int, ...] = (PERSON, RIDER, CAR, TRUCK, BUS, BICYCLE)
#: Classes on the ground, whose features take their depth from the ground plane.
GROUND_LABELS: tuple[int, ...] = (ROAD, SIDEWALK, TERRAIN)
#: Classes whose landmarks are down-weighted by the vegetation weight mu.
VEGETATION_LABELS: tuple[int, ...] = (VEGETATION,)

NAMES: dict[int, str] = {
    ROAD: "road",
    SIDEWALK: "sidewalk",
    BUILDING: "building",
    POLE: "pole",
    VEGETATION: "vegetation",
    TERRAIN: "terrain",
    SKY: "sky",
    PERSON: "person",
    RIDER: "rider",
    CAR: "car",
    TRUCK: "truck",
    BUS: "bus",
    BICYCLE: "bicycle",
}
