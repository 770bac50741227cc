"""Result exports for other screens: KML for Google Earth, CZML for Cesium, and their shared vocabulary."""
