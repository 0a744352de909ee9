<!DOCTYPE PickedPoints>
<PickedPoints>
 <point name="jaw00" active="1" x="1" y="2"/>
</PickedPoints>
